"""numba's on-disk cache follows an edit of the physics (issue 22, point 1).

Every compiled path is built from the physics source (:mod:`torcreep._kernels`) and
cached on disk. numba checks only the time stamp of the file a function is defined in,
so a kernel defined in one file that calls physics from another would keep the old
equations after an edit of that other file; the kernel factory therefore tags every
cache entry with the hash of every source it binds. This test edits the physics in a
copy of the package, runs every compiled path in two fresh interpreters that share one
cache folder, and compares each against the plain Python code of the same (edited)
copy: an independent second implementation, never cached.
"""

import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import torcreep

pytestmark = pytest.mark.skipif(importlib.util.find_spec("numba") is None,
                                reason="numba (the [fast] extra) is not installed")

#: Runs every compiled path and its plain Python counterpart; prints the largest
#: differences and a few values that the edit must change.
_SCRIPT = r"""
import json, warnings
import numpy as np
import torcreep
from torcreep.physics import polach
from torcreep.sim import field, lateral, twindisc
from torcreep.studies import _scenario_lanes

warnings.simplefilter("ignore", torcreep.CalibrationRangeWarning)
out = {"file": torcreep.__file__}
fma = torcreep.get_product("FM-A")
sc = field.FieldScenario(fma, field.Applicator(2e-4, 3), field.Traffic(40), 40.0)
ref = field.simulate_field_reference(sc, keep=[10, 40])
out["mu_ref"] = float(ref.mu[-1].mean())
for engine in field.ENGINES:
    if engine in ("auto", "diagonal"):
        continue
    got = field.simulate_field(sc, keep=[10, 40], engine=engine)
    out["field " + engine] = float(np.max(np.abs(got.mu - ref.mu)))
pre = field.prepare_passes(sc)  # a study's kind: its scenarios as the lanes of one vector
mu_lanes = _scenario_lanes.run_lanes(
    np.tile(pre.apply.astype(float), (3, 1)), np.tile(pre.band, (3, 1)), np.tile(pre.m0, (3, 1)),
    pre.f_p, pre.f_c, pre.loaded, np.array([9, 39]), fma.params, sc.polach.mu0, sc.n_points)[0]
out["study scenario lanes"] = float(np.max(np.abs(mu_lanes - ref.mu)))
lanes = lateral.Lanes(layout=lateral.TrackLayout(wander=3e-3), edge_share=0.1)
lref = lateral.simulate_lanes_reference(sc, lanes, keep=[40])
for engine in lateral.LANE_ENGINES:
    if engine in ("auto", "numpy"):
        continue
    got = lateral.simulate_lanes(sc, lanes, keep=[40], engine=engine)
    out["lanes " + engine] = float(np.max(np.abs(got.mu - lref.mu)))
applied = np.where(np.arange(200) % 7 == 0, 1e-5, 0.0)
m_py, c_py = twindisc.mass_history(fma, applied, 1.0, 1.0, engine="python")
m_nb, c_nb = twindisc.mass_history(fma, applied, 1.0, 1.0, engine="compiled")
out["consumed_ref"] = float(c_py.sum())
out["twin-disc mass_history"] = float(np.max(np.abs(c_nb - c_py)) / np.max(c_py))
rng = np.random.default_rng(22)
n = 64
args = (rng.uniform(2e4, 1e5, n), 10.0, rng.uniform(-0.05, 0.05, n), rng.uniform(-0.02, 0.02, n),
        rng.uniform(-0.5, 0.5, n), 6e-3, 5e-3, 4.9, 4.3, 1.9, 8e10)
fx_np, fy_np = polach.polach_creep_force_vec(*args, engine="numpy")
fx_nb, fy_nb = polach.polach_creep_force_vec(*args, engine="compiled")
out["Fx_ref"] = float(np.abs(fx_np).sum())
out["polach compiled"] = float(max(np.max(np.abs(fx_nb - fx_np)), np.max(np.abs(fy_nb - fy_np)))
                               / np.max(np.hypot(fx_np, fy_np)))
print(json.dumps(out))
"""

#: The edits: (file, old text, new text), each changing the equations visibly.
_EDITS = (
    ("physics/tor.py", "    rate = product.k0 + product.km1 * sat * f_p * f_c * f_i\n",
     "    rate = product.k0 + 2.0 * product.km1 * sat * f_p * f_c * f_i\n"),  # issue 22's
    ("physics/_polach_formulas.py", "    kAe = kA * eps\n", "    kAe = 0.5 * kA * eps\n"),
)

#: Largest accepted difference of a compiled path from the plain Python code. The
#: compiled field engine uses an exp within 1 ulp (docs/model.md: <= 1e-12 of the
#: reference); the others are bit-identical or equal to round-off. An engine with the
#: old equations is off by ~1e-2 (issue 22: mu off by 0.033).
_TOL = 1e-10


def _run(src: Path, cache: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src), "NUMBA_CACHE_DIR": str(cache)}
    env.pop("NUMBA_DISABLE_JIT", None)
    done = subprocess.run([sys.executable, "-c", _SCRIPT], env=env, capture_output=True,
                          text=True, timeout=900, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.slow  # .ci/run runs it (pytest -m slow)
def test_every_compiled_path_follows_an_edit_of_the_physics(tmp_path):
    pkg = Path(torcreep.__file__).parent
    src = tmp_path / "src"
    shutil.copytree(pkg, src / "torcreep", ignore=shutil.ignore_patterns("__pycache__"))
    cache = tmp_path / "numba_cache"
    before = _run(src, cache)  # compiles and fills the cache
    assert Path(before["file"]).is_relative_to(src)  # the copy, not the installed package
    for rel, old, new in _EDITS:
        f = src / "torcreep" / rel
        text = f.read_text()
        assert text.count(old) == 1, (rel, old)  # the edit still applies to the source
        f.write_text(text.replace(old, new))
    after = _run(src, cache)  # the same cache folder
    assert any(cache.rglob("*.nbi"))  # the kernels were cached (else the test proves nothing)
    # the edits changed the plain Python results (else the test proves nothing)
    for key in ("mu_ref", "consumed_ref", "Fx_ref"):
        assert abs(after[key] - before[key]) > 1e-3 * abs(before[key]), key
    paths = [k for k in before if k not in ("file", "mu_ref", "consumed_ref", "Fx_ref")]
    assert {"field compiled", "lanes compiled", "twin-disc mass_history",
            "polach compiled", "study scenario lanes"} <= set(paths)
    for k in paths:
        assert before[k] <= _TOL, (k, before[k])
    stale = {k: after[k] for k in paths if not after[k] <= _TOL}
    assert not stale, f"compiled paths that kept the old equations from the cache: {stale}"
    # without an edit the tags are the same in a new interpreter: the kernels are loaded
    # from the cache, none is compiled and written again (a tag that changed from one
    # process to the next would make the cache useless)
    files = {f: f.stat().st_mtime_ns for f in cache.rglob("*") if f.is_file()}
    again = _run(src, cache)
    assert {f: f.stat().st_mtime_ns for f in cache.rglob("*") if f.is_file()} == files
    assert again == after


def test_fingerprint_covers_bindings_constants_and_options():
    # No numba needed: the tag of a kernel is a function of what it binds. A bound
    # constant, a bound callee, a numba option each change it; the same inputs give the
    # same tag (deterministic within a process; across processes: the test above).
    from torcreep import _kernels
    from torcreep.physics import tor
    from torcreep.sim import _wavefront

    base = _kernels.fingerprint(_wavefront._staircase_source, {"W": 32})
    assert _kernels.fingerprint(_wavefront._staircase_source, {"W": 32}) == base
    assert _kernels.fingerprint(_wavefront._staircase_source, {"W": 16}) != base
    assert _kernels.fingerprint(_wavefront._staircase_source, {"W": 32}, inline="always") != base
    inter = _kernels.fingerprint(tor.interaction_kernel)
    # a callee rebound to another function (a copy of the same code under another name)
    # changes it; bound to the function it already calls, it does not
    twin = _kernels.rebound(tor.distribution_ratio, tor.distribution_ratio.__globals__,
                            "distribution_ratio_twin")
    assert _kernels.fingerprint(tor.interaction_kernel, {"distribution_ratio": twin}) != inter
    assert _kernels.fingerprint(tor.interaction_kernel,
                                {"distribution_ratio": tor.distribution_ratio}) == inter
    assert len(base) == 12 and int(base, 16) >= 0
