"""The scenarios of a task that share a kind run together (torcreep.studies._batched).

A task's rows must be those of its scenarios run one at a time (run_scenario:
FieldScenario + simulate_field + scenario_metrics, the path tests/test_sweep.py checks
against ``torcreep field``), bit for bit, errors and warnings included; and the metrics'
array form (metrics.profile_metrics) must equal the metrics taken point by point.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from torcreep._validation import PlausibilityWarning
from torcreep.studies import _batched, sweep
from torcreep.studies.metrics import clean_damage_rows, profile_metrics, zone_mask

pytest.importorskip("numba")
pytest.importorskip("pyarrow")


def _study(zones, band):
    return sweep.expand({
        "study": {"name": "kinds"},
        "base": {"track": {"length": 40.0}, "traffic": {"passes": 30}},
        "metrics": {"zones": zones, "passes": [11, 0], "band": band},
        "grid": {"product": ["FM-A", "TOR-oil"], "model.mu_clean": [0.5, 0.58],
                 # 300 g: a plausibility warning on that row; 1.5: an error in the worker
                 "dose": ["0.5 g", "2 g", "300 g"], "every": [1, 3],
                 "application.pickup_efficiency": [1.0, 0.8, 1.5]}})


@pytest.mark.parametrize("zones,band", [([[2.0, 10.0], [20.0, 30.0]], [0.2, 0.45]),
                                        ([[5.0, 25.0]], None), (None, [0.1, 0.6])])
def test_a_task_gives_the_rows_of_its_scenarios_one_at_a_time(zones, band, monkeypatch):
    st = _study(zones, band)
    assert len(st) == 72 and all(s.payload for s in st.specs)
    kinds = []
    real = _batched.run_kind
    monkeypatch.setattr(_batched, "run_kind", lambda t, m, p, *a: kinds.append(len(p)) or real(t, m, p, *a))
    got = sweep.run_batch(st.specs, False, "auto")
    # 2 products x 2 mu_clean: 4 kinds of 18 scenarios each, all run together
    assert sorted(kinds) == [18, 18, 18, 18]
    n_err = n_warn = 0
    for s, (h, row, prof, state) in zip(st.specs, got):
        ref, _ = sweep.run_scenario(s.payload, False, "auto")  # one at a time
        assert (h, prof, state) == (s.hash, None, "returned")
        assert set(row) == set(ref)
        for k in ref:
            if k in ("elapsed_s", "worker"):
                continue
            a, b = row[k], ref[k]
            same = a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))
            assert same, (k, a, b)  # the same arithmetic: bit for bit
        n_err += row["status"] == "error"
        n_warn += "300 g per activation" in row["warnings"]
    assert n_err == 24  # pickup_efficiency 1.5: a third of the rows, recorded, not raised
    assert n_warn == 24  # dose 300 g: a third of the rows warn (errors included)


def test_a_kind_with_extensions_runs_one_scenario_at_a_time():
    """Extensions may act on the applicator: such a kind is built whole per scenario."""
    st = sweep.expand({"base": {"track": {"length": 30.0}, "traffic": {"passes": 12},
                                "extensions": {"drift": -0.05, "drift_cycles": 10}},
                       "grid": {"dose": ["1 g", "2 g"]}})
    got = sweep.run_batch(st.specs, False, "auto")
    for s, (_, row, _, _) in zip(st.specs, got):
        ref, _ = sweep.run_scenario(s.payload, False, "auto")
        assert row["status"] == "ok", row["error"]
        assert row["mu_mean"] == ref["mu_mean"] and row["fi_surf_max"] == ref["fi_surf_max"]


def test_profile_metrics_equal_the_metrics_point_by_point():
    """Against T-gamma and FI_surf at every point (torcreep.sim.damage.field_damage's Eq. 2
    scaling written out here) and plain numpy reductions of the zone points."""
    from torcreep.sim.damage import clean_damage
    from torcreep.studies.scenario import study_from_dict

    with warnings.catch_warnings():  # a wheel without load is implausible: meant here
        warnings.simplefilter("ignore", PlausibilityWarning)
        sc = study_from_dict({"track": {"length": 30.0},
                              "traffic": {"passes": 6, "load": [90e3, 0.0, 110e3, 80e3, 100e3, 95e3],
                                          "spin": [0.0, 0.0, 0.0, 0.0, 0.3, 0.0]}}).scenario
    x = sc.x
    rng = np.random.default_rng(7)
    window = [2, 3, 4, 5, 6]
    mu = rng.uniform(0.1, 0.6, size=(3, len(window), x.size))  # 3 scenarios' profiles
    mask = zone_mask(x, [(1.0, 9.0), (15.0, 30.0)])
    got = profile_metrics(x, mu, mask, np.full(3, sc.polach.mu0), 0.01, (0.15, 0.55),
                          clean_damage_rows(sc, window))
    tg0, fi0, off = clean_damage(sc)
    rows = np.array(window) - 1
    for s in range(3):
        scale = mu[s] / sc.polach.mu0
        tg = (tg0[rows, None] * scale)[:, mask]
        fi = ((fi0 - off)[rows, None] * scale + off[rows, None])[:, mask]
        z = mu[s][:, mask]
        # sums in another order: to 1e-14 relative; extremes and shares exactly
        assert got["mu_mean"][s] == pytest.approx(z.mean(), rel=1e-14)
        assert (got["mu_min"][s], got["mu_max"][s]) == (z.min(), z.max())
        assert got["share_in_band"][s] == np.mean(np.all((z >= 0.15) & (z <= 0.55), axis=1))
        assert got["tgamma_mean_N"][s] == pytest.approx(tg.mean(), rel=1e-14)
        assert got["tgamma_max_N"][s] == tg.max()
        # pass 2 has no load: FI_surf is NaN there (no contact), so are its mean and maximum
        assert math.isnan(got["fi_surf_mean"][s]) and math.isnan(got["fi_surf_max"][s])
        assert math.isnan(fi.mean()) and math.isnan(fi.max())
        fin = fi[1:]  # the loaded passes 3..6
        tg_only = profile_metrics(x, mu[s:s + 1, 1:], mask, np.array([sc.polach.mu0]), 0.01, None,
                                  clean_damage_rows(sc, window[1:]))
        assert tg_only["fi_surf_mean"][0] == pytest.approx(fin.mean(), rel=1e-14)
        assert tg_only["fi_surf_max"][0] == fin.max()
        assert math.isnan(tg_only["share_in_band"][0])  # no band
        # reach: the window-mean profile is below mu_clean - 0.01 everywhere: never returns
        assert (got["reach_m"][s], got["reached"][s]) == (x[-1], False)


def test_expansion_hashes_are_the_canonical_json_of_the_payload():
    """The hash composed from each table's JSON (made once per table) is the hash of the
    whole payload's canonical JSON, so results stored before stay found."""
    st = sweep.expand({"base": {"track": {"length": 40.0}, "traffic": {"passes": 30}},
                       "traffic": {"mix": {"load": [90e3, 100e3], "speed": 20.0, "creepage": 0.01,
                                           "passes": 30}},
                       "grid": {"product": ["FM-A", "TOR-oil"], "traffic": ["mix"],
                                "traffic.load_factor": [1.0, 1.1], "dose": ["1 g", "2 g"]}})
    assert len({s.hash for s in st.specs}) == 8
    for s in st.specs:
        assert s.hash == sweep._hash({"v": sweep.SCHEMA_VERSION, "torcreep": sweep._version(),
                                      **s.payload})


def _kind_of(apps, P=40, length=30.0, mu0=0.5, unloaded=(7, 21)):
    """A kind's scenarios built directly: one traffic (passes ``unloaded``, 0-based, lifted),
    one product, one clean friction, the applicators ``apps``."""
    from torcreep.physics.polach import PolachParameters
    from torcreep.products.catalogue import get_product
    from torcreep.sim.field import FieldScenario, Traffic
    from torcreep.studies.metrics import MetricSettings

    Q = np.full(P, 95e3)
    Q[list(unloaded)] = 0.0
    scs = [FieldScenario(product=get_product("FM-B"), applicator=app,
                         traffic=Traffic(n_passes=P, Q=Q), track_length=length,
                         polach=PolachParameters(mu0=mu0)) for app in apps]
    with warnings.catch_warnings():  # a lifted wheel: implausible on purpose
        warnings.simplefilter("ignore")
        kind = _batched._Kind(scs[0], MetricSettings(passes=(3, 0)))
    return scs, kind


@pytest.mark.parametrize("rest_in_lanes", [True, False])
def test_scenario_lanes_equal_the_field_engine_bit_for_bit(monkeypatch, rest_in_lanes):
    """Two vectors of scenario lanes and 5 scenarios more (in a vector of their own, or one
    by one through the wavefront), patterns with first and last passes, two lifted
    wheels: each scenario's kept profiles, final rail and ledger equal simulate_field's
    bit for bit (the same interactions in the same order: the wavefront engine's), and
    the plain reference loop (simulate_field_reference, scalar numpy) to 1e-12
    (docs/model.md: the compiled engine is within ~1e-13 relative of it)."""
    from torcreep.sim.field import Applicator, prepare_passes, simulate_field, simulate_field_reference
    from torcreep.studies._scenario_lanes import LANES

    S = 2 * LANES + 5
    apps = [Applicator(dose=(1 + s) * 1e-5, every=1 + s % 4, first_pass=1 + s % 3,
                       last_pass=0 if s % 5 else 30, pickup_efficiency=0.6 + 0.01 * s)
            for s in range(S)]
    scs, kind = _kind_of(apps)
    monkeypatch.setattr(_batched, "_lanes_pay", lambda *a: rest_in_lanes)
    apply, dispensed, band, m0 = _batched._applications(kind, apps)
    mu, rail, consumed, carried = _batched._simulate(kind, apply, band, m0, scs[0].product.params,
                                                     0.5)
    assert mu.shape == (S, 38, kind.n)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for s, sc in enumerate(scs):
            pre = prepare_passes(sc)  # the applications, as the field engines compute them
            for a, b in ((apply[s], pre.apply), (band[s], pre.band), (m0[s], pre.m0),
                         (dispensed[s], pre.dispensed)):
                assert np.array_equal(a, b)
            ref = simulate_field(sc, keep=kind.window, summaries=False)
            assert np.array_equal(mu[s], ref.mu), s
            assert np.array_equal(rail[s], ref.m_rail[-1]), s
            assert (consumed[s], carried[s]) == (ref.ledger["consumed_kg"],
                                                 ref.ledger["carried_off_kg"]), s
            if s % 9 == 0:  # the plain loop is slow: a few of them
                plain = simulate_field_reference(sc, keep=kind.window)
                np.testing.assert_allclose(mu[s], plain.mu, rtol=1e-12, atol=0)
    # the lifted passes (8 and 22; rows 5 and 19 of the window from pass 3) leave friction clean
    assert np.all(mu[:, [5, 19]] == 0.5)


def test_threads_for_kinds_of_a_vector_of_scenarios_processes_otherwise():
    """threads_pay: a LocalCluster of threads where most scenarios run as scenario lanes
    (kinds of at least LANES scenarios, whose kernel releases Python's lock)."""
    from torcreep.studies._scenario_lanes import LANES

    base = {"track": {"length": 30.0}, "traffic": {"passes": 10}}
    doses = [f"{0.1 * (k + 1):.1f} g" for k in range(LANES)]
    one_kind = sweep.expand({"base": base, "grid": {"dose": doses}})
    assert sweep.threads_pay(one_kind.specs)
    assert not sweep.threads_pay(one_kind.specs, profiles=True)  # profiles: one at a time
    # every scenario a kind of its own (a product parameter each): the wavefront, one by one
    own = sweep.expand({"base": base, "grid": {"product.km": [1e-6 * (k + 1) for k in range(LANES)]}})
    assert not sweep.threads_pay(own.specs)
    # half and half: threads
    assert sweep.threads_pay(one_kind.specs + own.specs)
    assert not sweep.threads_pay(one_kind.specs[:-1] + own.specs)


def test_a_local_cluster_of_threads_gives_the_rows_of_one_scenario_at_a_time(tmp_path,
                                                                             monkeypatch):
    """The study of the first test on a LocalCluster of two worker threads, in tasks of a
    kind each, interrupted (Ctrl-C) after its first task arrived while the others are
    held back, and run again: every scenario once in the dataset (the held-back tasks,
    finishing after the interrupted run, write nothing), and the rows, warnings and
    errors included, equal run_scenario's one at a time (warnings are recorded one thread
    at a time: torcreep.studies._recording)."""
    import threading

    pytest.importorskip("distributed")
    pq = pytest.importorskip("pyarrow.parquet")
    st = _study([[5.0, 25.0]], [0.2, 0.45])
    out = tmp_path / "out"
    real, real_kind = sweep._completed, _batched.run_kind
    calls, release = [], threading.Event()

    def held(template, msgs, payloads, *a, **k):  # every kind of the study after the
        if len(payloads) == 18:  # first waits (at most 3 s) for the interrupt (not warm()'s)
            calls.append(1)
            if len(calls) > 1:
                release.wait(3.0)
        return real_kind(template, msgs, payloads, *a, **k)

    def interrupted(client, futures, timeout):  # Ctrl-C once the first task arrived
        for item in real(client, futures, timeout):
            yield item
            raise KeyboardInterrupt

    monkeypatch.setattr(_batched, "run_kind", held)
    monkeypatch.setattr(sweep, "_completed", interrupted)
    with pytest.raises(KeyboardInterrupt):
        sweep.run_sweep(st, out, workers=2, processes=False, progress=False, batch=18)
    release.set()
    monkeypatch.setattr(sweep, "_completed", real)
    monkeypatch.setattr(_batched, "run_kind", real_kind)
    assert len(list((out / "results").glob("*.parquet"))) == 1  # 4 tasks, one stored
    rep = sweep.run_sweep(st, out, workers=2, processes=False, progress=False, batch=18)
    assert rep.scheduler == "a LocalCluster of 2 worker(s) (threads of this process)"
    assert (rep.skipped, rep.computed, rep.errors, rep.failed) == (18, 54, 18, 0)
    stored = [h for p in (out / "results").glob("*.parquet")
              for h in pq.read_table(p, columns=["hash"]).column(0).to_pylist()]
    assert sorted(stored) == sorted(s.hash for s in st.specs)  # every scenario once
    rows = sweep.read_results(out, st).to_pylist()
    assert sum(r["status"] == "error" for r in rows) == 24
    for s, row in zip(st.specs, rows):
        ref, _ = sweep.run_scenario(s.payload, False, "auto")
        for k in ref:
            if k in ("elapsed_s", "worker"):
                continue
            a, b = row[k], ref[k]
            same = a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))
            assert same, (k, a, b)
