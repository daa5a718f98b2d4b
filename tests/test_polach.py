"""Polach's creep force model: exact limits, parameter sets, scalar = vector (R19, R20)."""

import importlib.util
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import torcreep
from torcreep import PolachParameters

E, NU = 210e9, 0.3
G = torcreep.shear_modulus(E, NU)
Q = 80e3
ELL = torcreep.hertz_ellipse(Q)
A_, B_ = ELL.a, ELL.b
C11, C22, C23 = torcreep.kalker_coefficients(A_ / B_, NU)


def force(cx, cy=0.0, spin=0.0, v=10.0, params=torcreep.POLACH_REPORT, q=Q):
    return torcreep.polach_creep_force(q, v, cx, cy, spin, A_, B_, C11, C22, C23, G, params)


@pytest.mark.parametrize("params", [torcreep.POLACH_REPORT, torcreep.POLACH_1999,
                                    torcreep.POLACH_DRY, torcreep.POLACH_WET])
def test_small_creepage_slope(params):
    # R19: dF/ds -> G a b c11 (kA + kS)/2 (Kalker's linear law for kA = kS = 1).
    # At s = 1e-8, eps ~ 1e-5: the relative error is O(eps^2) ~ 1e-10; rtol 1e-7.
    s = 1e-8
    Fx, Fy = force(s, v=0.0, params=params)
    assert Fx / s == pytest.approx(-G * A_ * B_ * C11 * (params.kA + params.kS) / 2, rel=1e-7)
    assert Fy == 0.0
    Fx, Fy = force(0.0, cy=s, v=0.0, params=params)
    assert Fy / s == pytest.approx(-G * A_ * B_ * C22 * (params.kA + params.kS) / 2, rel=1e-7)


def test_saturation_tends_to_mu_Q():
    # R19: |F| -> mu Q as eps -> infinity. Expanding F for large eps:
    # F/(mu Q) = 1 + (2/pi)[1/(kA eps) - 1/(kS eps) - 1/(kA eps)^3 + 1/(3 (kS eps)^3)]
    # + O(eps^-5); at s = 1 (eps ~ 240) the rest is ~1e-11: rtol 1e-10.
    p = PolachParameters(0.5, 1.0, 0.4, 1.0, 1.0)
    Fx, _ = force(1.0, params=p)
    eps = math.pi * G * A_ * B_ * C11 * 1.0 / (4 * Q * p.mu0)
    xa, xs = p.kA * eps, p.kS * eps
    expected = 1 + (2 / math.pi) * (1 / xa - 1 / xs - 1 / xa**3 + 1 / (3 * xs**3))
    assert -Fx / (p.mu0 * Q) == pytest.approx(expected, rel=1e-10)
    # kA = kS: the 1/eps terms cancel, |F| -> mu Q to O(eps^-3)
    Fx, _ = force(1.0)
    assert -Fx == pytest.approx(0.58 * Q, rel=1e-6)


def test_small_pure_spin_is_kalkers_linear_law():
    # R19: small pure spin gives F_y = -G (ab)^1.5 c23 phi (Kalker). The next
    # term is O(eps_psi^2); at phi = 1e-6 1/m eps_psi ~ 1e-5, so rtol 1e-7.
    phi = 1e-6
    Fx, Fy = force(0.0, 0.0, phi)
    assert Fx == 0.0
    assert Fy == pytest.approx(-G * (A_ * B_) ** 1.5 * C23 * phi, rel=1e-7)


def test_force_opposes_creepage_and_zero_without_creep_or_load():
    Fx, Fy = force(0.01, 0.005)
    assert Fx < 0 and Fy < 0
    Fx, Fy = force(-0.01, -0.005)
    assert Fx > 0 and Fy > 0
    assert force(0.0) == (0.0, 0.0)
    assert force(0.01, q=0.0) == (0.0, 0.0)


def test_friction_falling_with_slip_velocity_published_sets():
    # R20, Polach (2005) eq. 12 with the recommended dry set: mu(0) = mu0,
    # mu(inf) = A mu0, and mu(w) = mu0[(1-A) exp(-B w) + A] at w = 1 m/s.
    d = torcreep.POLACH_DRY
    assert (d.mu0, d.kA, d.kS, d.A, d.B) == (0.55, 1.00, 0.40, 0.40, 0.60)
    w = torcreep.POLACH_WET
    assert (w.mu0, w.kA, w.kS, w.A, w.B) == (0.30, 0.30, 0.10, 0.40, 0.20)
    assert torcreep.polach_friction_coefficient(0.55, 0.0, 0.4, 0.6) == pytest.approx(0.55, rel=1e-15)
    assert torcreep.polach_friction_coefficient(0.55, 1.0, 0.4, 0.6) == pytest.approx(
        0.55 * (0.6 * math.exp(-0.6) + 0.4), rel=1e-15)
    assert torcreep.polach_friction_coefficient(0.55, 1e4, 0.4, 0.6) == pytest.approx(0.22, rel=1e-12)


@pytest.mark.parametrize("params", [torcreep.POLACH_DRY, torcreep.POLACH_WET])
def test_published_sets_give_a_falling_creep_curve(params):
    # With A < 1 the adhesion has a maximum and falls towards A mu0 at large
    # slip (Polach 2005, Fig. 4-6). At v = 20 m/s, s = 1: w = 20 m/s, exp(-B w) < 0.02.
    s = np.geomspace(1e-4, 1.0, 400)
    Fx, Fy = torcreep.polach_creep_force_vec(Q, 20.0, s, 0.0, 0.0, A_, B_, C11, C22, C23, G, params)
    adh = -Fx / Q
    i = int(np.argmax(adh))
    assert 0 < i < len(s) - 1
    assert adh[-1] < adh[i]
    limit = params.mu0 * ((1 - params.A) * math.exp(-params.B * 20.0) + params.A)
    assert adh[-1] == pytest.approx(limit, rel=0.02)  # eps finite: kA, kS terms ~1 %


def test_scalar_and_vector_paths_agree_to_round_off():
    # Same expressions in the same order; math vs numpy transcendental
    # functions may differ by an ulp or two: rtol 1e-13.
    rng = np.random.default_rng(20261214)
    n = 2000
    q = rng.uniform(0, 150e3, n)
    q[:20] = 0.0
    v = rng.uniform(0, 40, n)
    cx = rng.uniform(-0.2, 0.2, n)
    cy = rng.uniform(-0.05, 0.05, n)
    spin = rng.uniform(-2, 2, n)
    cx[20:40] = 0.0
    cy[30:50] = 0.0
    spin[40:60] = 0.0
    for params in (torcreep.POLACH_REPORT, torcreep.POLACH_DRY):
        Fx, Fy = torcreep.polach_creep_force_vec(q, v, cx, cy, spin, A_, B_, C11, C22, C23, G, params)
        ref = np.array([torcreep.polach_creep_force(q[i], v[i], cx[i], cy[i], spin[i], A_, B_,
                                                    C11, C22, C23, G, params) for i in range(n)])
        np.testing.assert_allclose(Fx, ref[:, 0], rtol=1e-13, atol=1e-9)
        np.testing.assert_allclose(Fy, ref[:, 1], rtol=1e-13, atol=1e-9)
        assert np.all(np.isfinite(Fx)) and np.all(np.isfinite(Fy))


def test_eq2_scaling_scales_level_and_slope():
    # R5 / Eq. 2: the product curve is the clean curve times mu/mu_clean, so
    # the initial slope and the saturation level both scale.
    mu = 0.29
    s = np.array([1e-6, 0.5])
    Fx_c, _ = torcreep.tor_creep_force_vec(Q, 10.0, s, 0.0, 0.0, 0.58, A_, B_)
    Fx_p, _ = torcreep.tor_creep_force_vec(Q, 10.0, s, 0.0, 0.0, mu, A_, B_)
    np.testing.assert_allclose(Fx_p / Fx_c, mu / 0.58, rtol=1e-15)
    assert -Fx_p[1] == pytest.approx(mu * Q, rel=1e-5)


# --- the compiled path (issue 14): the same polach_forces compiled by numba, one loop over the contacts

requires_numba = pytest.mark.skipif(importlib.util.find_spec("numba") is None,
                                    reason="numba (torcreep[fast]) not installed")
PARAM_SETS = [torcreep.POLACH_REPORT, torcreep.POLACH_1999, torcreep.POLACH_DRY, torcreep.POLACH_WET]


def _seeded_grid(n=4000, seed=20261214):
    """Contacts over the model's range, with every special case in blocks.

    Zero load, zero creepage (no force), pure spin, pure cx or cy, saturation
    (|c| up to 1, eps ~ 1e2-1e3), light loads with spin (eps_psi large, where
    K_M cancels), and tiny creepages (the linear range).
    """
    rng = np.random.default_rng(seed)
    q = rng.uniform(1e3, 150e3, n)
    v = rng.uniform(0.0, 40.0, n)
    cx = rng.uniform(-0.2, 0.2, n)
    cy = rng.uniform(-0.05, 0.05, n)
    spin = rng.uniform(-2.0, 2.0, n)
    q[:100] = 0.0                                            # zero load
    cx[100:200] = cy[100:200] = spin[100:200] = 0.0         # no creepage at all
    cx[200:300] = cy[200:300] = 0.0                         # pure spin
    cy[300:400] = spin[300:400] = 0.0                       # pure longitudinal
    cx[400:500] = spin[400:500] = 0.0                       # pure lateral
    cx[500:700] = rng.uniform(-1.0, 1.0, 200)               # saturation
    cy[600:700] = rng.uniform(-1.0, 1.0, 100)
    q[700:900] = rng.uniform(500.0, 3e3, 200)               # light load: eps_psi large
    cx[900:1000] = rng.uniform(-1e-7, 1e-7, 100)            # linear range
    cy[900:1000] = rng.uniform(-1e-7, 1e-7, 100)
    spin[900:1000] = rng.uniform(-1e-5, 1e-5, 100)
    return q, v, cx, cy, spin


def _assert_round_off(F, F_ref, rtol=1e-12):
    # Relative to the contact's force magnitude |F| (a component may vanish while the
    # other does not); contacts without force must give exactly zero on every path.
    Fx, Fy = F
    Rx, Ry = F_ref
    mag = np.hypot(Rx, Ry)
    zero = mag == 0.0
    assert np.all(Fx[zero] == 0.0) and np.all(Fy[zero] == 0.0)
    assert np.all(np.isfinite(Fx)) and np.all(np.isfinite(Fy))
    err = np.maximum(np.abs(Fx - Rx), np.abs(Fy - Ry))[~zero] / mag[~zero]
    assert np.all(err <= rtol), err.max()


def _scalar_reference(q, v, cx, cy, spin, params):
    return np.array([torcreep.polach_creep_force(q[i], v[i], cx[i], cy[i], spin[i], A_, B_,
                                                 C11, C22, C23, G, params)
                     for i in range(q.size)]).T


@requires_numba
@pytest.mark.parametrize("params", PARAM_SETS)
def test_compiled_numpy_and_scalar_paths_agree_to_round_off(params):
    # One formulation, three evaluations: the scalar path (math module), numpy, and
    # numba. The compiled loop runs the scalar path's IEEE operations but its own exp and
    # atan (physics/_vmath.py, within 1 ulp, vectorised; ~97 % of forces bit-identical,
    # <= 4.8e-16 of |F| on this grid), numpy's own exp/atan may differ by an ulp
    # (<= 6e-16 of |F| seen). rtol 1e-12 of |F| for each pair: room for other platforms'
    # libm and for the cancellation in K_M at large eps_psi, which magnifies a last-bit
    # difference (1e-11 of Fy seen when one path used pow for cubes).
    q, v, cx, cy, spin = _seeded_grid()
    ref = _scalar_reference(q, v, cx, cy, spin, params)
    args = (q, v, cx, cy, spin, A_, B_, C11, C22, C23, G, params)
    comp = torcreep.polach_creep_force_vec(*args, engine="compiled")
    nump = torcreep.polach_creep_force_vec(*args, engine="numpy")
    _assert_round_off(comp, ref)
    _assert_round_off(nump, ref)
    _assert_round_off(comp, nump)


def test_element_loop_run_as_python_is_the_scalar_path():
    # The loop numba compiles (_polach_formulas.polach_elements), run as plain Python, calls
    # polach_forces with the math backend contact by contact: exactly polach_creep_force
    # (check=False).
    from torcreep.physics import _polach_formulas

    q, v, cx, cy, spin = (x[:300] for x in _seeded_grid(seed=7))
    p = torcreep.POLACH_DRY
    Fx, Fy = np.empty(q.size), np.empty(q.size)
    shared = [np.full(q.size, x) for x in (A_, B_, C11, C22, C23, G, p.mu0, p.kA, p.kS, p.A, p.B)]
    _polach_formulas.polach_elements(q, v, cx, cy, spin, *shared, Fx, Fy)
    ref = [torcreep.polach_creep_force(float(q[i]), float(v[i]), float(cx[i]), float(cy[i]),
                                       float(spin[i]), A_, B_, C11, C22, C23, G, p, check=False)
           for i in range(q.size)]
    assert [(float(x), float(y)) for x, y in zip(Fx, Fy)] == ref


@requires_numba
def test_compiled_path_broadcasts_like_numpy():
    # Arrays of any broadcastable shapes, parameters given per contact (the diagnosis
    # passes mu0 as an array), a and b per contact: the numpy path's shapes, its values
    # to round-off (rtol as above).
    rng = np.random.default_rng(3)
    q = rng.uniform(20e3, 120e3, (5, 1))
    cx = rng.uniform(-0.05, 0.05, (1, 7))
    a, b = A_ * (q / Q) ** (1 / 3), B_ * (q / Q) ** (1 / 3)
    p = PolachParameters(rng.uniform(0.3, 0.6, (5, 7)), 0.8, 0.4, 0.5, 0.6)
    args = (q, 15.0, cx, 0.002, 0.3, a, b, C11, C22, C23, G, p)
    comp = torcreep.polach_creep_force_vec(*args, engine="compiled")
    nump = torcreep.polach_creep_force_vec(*args, engine="numpy")
    assert comp[0].shape == nump[0].shape == comp[1].shape == (5, 7)
    _assert_round_off((comp[0].ravel(), comp[1].ravel()), (nump[0].ravel(), nump[1].ravel()))
    # all scalars: 0-d arrays, as numpy gives
    one = [torcreep.polach_creep_force_vec(80e3, 10.0, 0.01, 0.0, 0.2, A_, B_, C11, C22, C23, G,
                                           engine=e) for e in ("compiled", "numpy")]
    assert one[0][0].shape == one[0][1].shape == one[1][0].shape == ()
    _assert_round_off([np.atleast_1d(f) for f in one[0]], [np.atleast_1d(f) for f in one[1]])
    # no contacts: empty arrays of the broadcast shape
    none = torcreep.polach_creep_force_vec(np.zeros((0, 3)), 10.0, 0.01, 0.0, 0.0, A_, B_, C11,
                                           C22, C23, G, engine="compiled")
    assert none[0].shape == none[1].shape == (0, 3)


@requires_numba
def test_shared_inputs_as_floats_give_the_bits_of_arrays(monkeypatch):
    # The ellipse and the parameters go into the kernel as floats when all contacts share
    # them (computed once, before the loop) and as arrays otherwise: the same operations
    # per contact, so the same bits, whichever of the four kernels runs.
    from torcreep.physics import _polach_compiled

    used = []
    kernel = _polach_compiled._kernel
    monkeypatch.setattr(_polach_compiled, "_kernel", lambda s: used.append(s) or kernel(s))

    q, v, cx, cy, spin = _seeded_grid(3000, seed=13)
    p = torcreep.POLACH_WET
    n = q.size
    full = [np.full(n, x) for x in (A_, B_, C11, C22, C23, G)]
    p_full = PolachParameters(*(np.full(n, getattr(p, k)) for k in ("mu0", "kA", "kS", "A", "B")))
    runs = [_polach_compiled.polach_creep_force(q, v, cx, cy, spin, *ellipse, params)
            for ellipse in ((A_, B_, C11, C22, C23, G), full) for params in (p, p_full)]
    for Fx, Fy in runs[1:]:
        assert np.array_equal(Fx, runs[0][0]) and np.array_equal(Fy, runs[0][1])
    assert used == [(False, True, True), (False, True, False), (False, False, True),
                    (False, False, False)]  # shared groups as floats, the others as arrays
    Fx, Fy = np.empty(n), np.empty(n)  # into given arrays: the same bits again
    got = _polach_compiled.polach_creep_force(q, v, cx, cy, spin, A_, B_, C11, C22, C23, G, p,
                                              out=(Fx, Fy))
    assert np.shares_memory(got[0], Fx) and np.shares_memory(got[1], Fy)
    assert np.array_equal(Fx, runs[0][0]) and np.array_equal(Fy, runs[0][1])


@requires_numba
def test_compiled_loop_vectorises_without_calls():
    # The point of physics/_vmath.py (issue 22): with exp and atan as arithmetic and every
    # where a select, LLVM's loop vectoriser turns the contact loop into SIMD operations on
    # <W x double> (W = 4 with AVX2, 2 with SSE2 or NEON), and no call to a math library is
    # left (libm's exp and atan kept the contacts one after the other: 0.32x the C
    # yardstick). Compiled afresh (cache=False): numba cannot show cached code.
    from torcreep.physics import _polach_compiled

    kernel = _polach_compiled.build_kernel((False, True, True), cache=False)  # the common one
    ir = "\n".join(kernel.inspect_llvm().values())
    assert re.search(r"fdiv <\d+ x double>", ir)
    assert re.search(r"call <\d+ x double> @llvm\.sqrt\.v\d+f64", ir)
    assert not re.search(r"@(exp|atan|llvm\.exp\.f64|pow)\b", ir)


@requires_numba
def test_threads_split_the_contacts_without_changing_a_bit():
    # The kernel on chunks of the contacts (CHUNK each, shared inputs written out to a
    # buffer): each contact is computed by the same code from the same inputs, whichever
    # chunk and thread it falls in. 50 000 contacts: four chunks, the last one short.
    from torcreep.physics import _polach_compiled

    q, v, cx, cy, spin = _seeded_grid(50_000, seed=11)
    args = (q, v, cx, cy, spin, A_, B_, C11, C22, C23, G, torcreep.POLACH_WET)
    one = _polach_compiled.polach_creep_force(*args, threads=1)
    two = _polach_compiled.polach_creep_force(*args, threads=2)
    assert np.array_equal(one[0], two[0]) and np.array_equal(one[1], two[1])


@requires_numba
def test_auto_engine_chooses_by_size_alone(monkeypatch):
    # "auto": numpy below COMPILED_MIN_CONTACTS contacts, compiled from there on (numba
    # installed); the choice depends on the call only, so it is bit-for-bit one of the two.
    from torcreep.physics import _polach_compiled

    monkeypatch.setattr(_polach_compiled, "COMPILED_MIN_CONTACTS", 1000)
    q, v, cx, cy, spin = _seeded_grid(2000, seed=5)
    for n, engine in ((999, "numpy"), (1000, "compiled")):
        args = (q[:n], v[:n], cx[:n], cy[:n], spin[:n], A_, B_, C11, C22, C23, G,
                torcreep.POLACH_DRY)
        auto = torcreep.polach_creep_force_vec(*args)
        chosen = torcreep.polach_creep_force_vec(*args, engine=engine)
        assert np.array_equal(auto[0], chosen[0]) and np.array_equal(auto[1], chosen[1])


def test_without_numba_auto_is_the_numpy_path(monkeypatch):
    # Without the [fast] extra "auto" falls back to numpy at any size (bit-identical
    # to engine="numpy"), and engine="compiled" says which extra to install.
    from torcreep.physics import _polach_compiled

    monkeypatch.setattr(_polach_compiled, "available", lambda: False)
    monkeypatch.setitem(sys.modules, "numba", None)  # import numba fails
    n = _polach_compiled.COMPILED_MIN_CONTACTS
    q, v, cx, cy, spin = _seeded_grid(n, seed=9)
    args = (q, v, cx, cy, spin, A_, B_, C11, C22, C23, G, torcreep.POLACH_WET)
    auto = torcreep.polach_creep_force_vec(*args)
    nump = torcreep.polach_creep_force_vec(*args, engine="numpy")
    assert np.array_equal(auto[0], nump[0]) and np.array_equal(auto[1], nump[1])
    with pytest.raises(ModuleNotFoundError, match=re.escape(
            "the compiled engines (field simulator, Polach on many contacts) needs the optional "
            "package 'numba', which is not "
            "installed: pip install 'torcreep[fast]'")):
        torcreep.polach_creep_force_vec(*args, engine="compiled")


def test_unknown_engine_is_an_error_naming_the_choices():
    with pytest.raises(ValueError, match=re.escape(
            "engine = 'compile' is not one of 'auto', 'compiled', 'numpy' (did you mean 'compiled'?)")):
        torcreep.polach_creep_force_vec(Q, 10.0, 0.01, 0.0, 0.0, A_, B_, C11, C22, C23, G,
                                        engine="compile")


def test_small_calls_do_not_import_numba():
    # The FMU's path (and the explorer's handful of contacts) must not load numba: a
    # fresh interpreter evaluating a few hundred contacts through both entry points.
    code = (
        "import sys, numpy as np\n"
        "from torcreep.physics.creep import tor_creep_force_vec\n"
        "from torcreep.physics.contact import hertz_ellipse\n"
        "e = hertz_ellipse(80e3)\n"
        "s = np.linspace(0, 0.06, 500)\n"
        "Fx, Fy = tor_creep_force_vec(80e3, 10.0, s, 0.0, 0.1, 0.3, e.a, e.b)\n"
        "assert np.all(Fx[1:] < 0)\n"
        "print('numba' in sys.modules)\n")
    env = dict(os.environ, PYTHONPATH=str(Path(torcreep.__file__).resolve().parents[1]))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=120, check=True).stdout
    assert out.strip() == "False"


def test_tor_creep_force_vec_kalker_per_distinct_ratio_equals_scalar_path():
    # Contacts of three loads (three a/b, each many times) and one lone shape: the
    # coefficients looked up once per distinct a/b give each contact those of its own
    # a/b, so every contact equals tor_creep_force (the scalar path, its own Kalker
    # lookup) to round-off (numpy vs math: rtol 1e-12 of |F|).
    rng = np.random.default_rng(17)
    loads = rng.choice([40e3, 80e3, 120e3], 600)
    geom = torcreep.WheelRailGeometry()
    a, b = geom.semi_axes(loads)
    a[0] *= 1.3  # a different shape for one contact
    cx = rng.uniform(-0.03, 0.03, 600)
    spin = rng.uniform(-0.5, 0.5, 600)
    Fx, Fy = torcreep.tor_creep_force_vec(loads, 12.0, cx, 0.001, spin, 0.4, a, b)
    ref = np.array([torcreep.tor_creep_force(loads[i], 12.0, cx[i], 0.001, spin[i], 0.4, a[i], b[i])
                    for i in range(600)]).T
    _assert_round_off((Fx, Fy), ref)


@requires_numba
@settings(max_examples=300, deadline=None)
@given(q=st.one_of(st.just(0.0), st.floats(1.0, 200e3)), v=st.floats(0.0, 60.0), cx=st.floats(-1.0, 1.0),
       cy=st.floats(-1.0, 1.0), spin=st.floats(-5.0, 5.0), load=st.floats(10e3, 200e3),
       params=st.sampled_from(PARAM_SETS))
def test_compiled_equals_scalar_path_for_any_contact(q, v, cx, cy, spin, load, params):
    # Property: any contact in the validated ranges (any ellipse from a Hertz load), the
    # compiled path gives the scalar path's forces to 1e-12 of |F| (reason as above).
    # Loads from 1 N: at ~1e-266 N the scalar path's float ** 2 overflows (OverflowError).
    ell = torcreep.hertz_ellipse(load)
    c = torcreep.kalker_coefficients(ell.a / ell.b, NU)
    ref = torcreep.polach_creep_force(q, v, cx, cy, spin, ell.a, ell.b, *c, G, params)
    got = torcreep.polach_creep_force_vec([q, q], v, cx, cy, spin, ell.a, ell.b, *c, G, params,
                                          engine="compiled")
    _assert_round_off(got, (np.full(2, ref[0]), np.full(2, ref[1])))
