"""Dask preload of the LocalCluster's workers: the compiled kernels loaded before any task.

``distributed`` runs :func:`dask_setup` in each worker process as it starts, before the
worker joins the cluster: the cluster is ready when its workers can run a scenario at
once. The kernels come from numba's cache, which the client filled before starting the
workers (:func:`torcreep.studies.sweep.warm`), so no worker compiles anything. numba is
imported without scipy (the workers of a LocalCluster run only torcreep's tasks).
pyarrow's Parquet writer is loaded too, in a thread (the worker joins meanwhile): its
first table from Python values imports pandas (about a second), which would otherwise
land in the first task.
"""

from __future__ import annotations

__all__ = ["dask_setup"]


def dask_setup(worker=None) -> None:
    """Load numba (without scipy), the kernels a sweep runs and the Parquet writer."""
    import threading

    from torcreep.sim._fastloop import import_numba_without_scipy
    from torcreep.studies.sweep import parquet_writer, warm

    import_numba_without_scipy()
    warm()
    threading.Thread(target=parquet_writer, name="torcreep-parquet-import", daemon=True).start()
