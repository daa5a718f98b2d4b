"""The TorCreep FMU as a multibody host uses it: exact state restore, atomic steps,
outputs inside their bounds, the host's contact ellipse, creep stiffness, the
model description's dependencies, bounds and GUID, the incremental ledger."""

import dataclasses
import json
import math
import sys
import zipfile
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from fmpy import read_model_description

import torcreep
import torcreep.sim.rail as rail
from fmu_driver import Driver
from rail_faults import Fault, rail_model
from torcreep.fmu.variables import output_dependencies
from torcreep.physics.creep import WheelRailGeometry, tor_creep_force, tor_creep_force_jacobian
from torcreep.physics.polach import PolachParameters
from torcreep.physics.tor import creepage_factor, pressure_factor, wheel_rail_interaction
from torcreep.products.catalogue import builtin_catalogue_path
from torcreep.sim.rail import (
    ADHESION_MAX,
    INPUT_RANGES,
    INPUTS,
    OUTPUTS,
    PARAMETER_RANGES,
    RailCoSimulation,
    RailParameters,
)

SPACING = np.array([0.0, 2.5, 17.5, 20.0])  # two bogies [m]
IN_NAMES = [f"wheel[{k}].{n}" for k in range(1, 5) for n, _, _ in INPUTS]
WHEEL_OUT = [n for n, _, _ in OUTPUTS]
OUT_NAMES = [f"wheel[{k}].{n}" for k in range(1, 5) for n in WHEEL_OUT] + \
    ["applied_mass", "consumed_mass", "mass_on_track", "mass_carried_off"]
STIFF = ("dFx_dcx", "dFx_dcy", "dFy_dcx", "dFy_dcy", "dFx_dspin", "dFy_dspin")


def _inputs(t, x0=-1.0 - SPACING, v=12.0, a=None, b=None, y=None):
    """A reference drive: a 4-wheel vehicle at speed v, loads and creepages varying in time."""
    rows = []
    for k in range(4):
        Q = 80e3 + 10e3 * math.sin(0.7 * t + k)
        cx = 0.02 + 0.01 * math.sin(0.5 * t + 0.3 * k)
        cy = 0.002 * (1 + k % 2)
        spin = 0.3 if k % 2 == 0 else -0.1
        rows.append([Q, v, cx, cy, spin, x0[k] + v * t,
                     0.0 if a is None else a[k], 0.0 if b is None else b[k],
                     0.0 if y is None else y(t, k)])
    return [value for row in rows for value in row]


def _state_of(d):
    """The model's hidden state from the serialized FMU state (JSON, docs/fmu.md)."""
    return json.loads(d.serialized_state().decode())["__model__"]


def _row(d):
    return np.concatenate([d.outputs(OUT_NAMES), [d.get("axles_counted")]])


def _drive(d, n, dt=0.05, **kw):
    rows = []
    for _ in range(n):
        d.set_reals(IN_NAMES, _inputs(d.t + dt, **kw))
        assert d.step(dt) == "ok", d.log[-3:]
        rows.append(_row(d))
    return np.array(rows)


# --- 1. state restore is independent of the instance's own history -------------------------

A_PARAMS = {"product": "TOR-oil", "track_length": 300.0, "dose": 3e-4, "apply_every": 2}


@pytest.mark.parametrize("other", [
    {},  # the defaults: FM-A, 300 m
    {"track_length": 60.0},  # the IndexError
    {"product": "FM-B", "dose": 1e-4, "track_length": 120.0, "wheel_radius": 0.5,
     "preceding_axles": 3},
])
def test_state_restores_into_an_instance_with_other_parameters(fmu_path, other):
    # Issue 9, item 1: a state restored into an instance initialised with other
    # parameters and positions (and its own history) continues bit-identically
    # to the original for 1000 steps (array_equal: nothing may differ at all).
    a = Driver(fmu_path, instance_name="original", params=A_PARAMS)
    a.init()
    _drive(a, 150)
    blob, t = a.serialized_state(), a.t
    cont_a = _drive(a, 1000)
    b = Driver(fmu_path, instance_name="other", params=other)
    b.set(**{f"wheel[{k + 1}].x": x for k, x in enumerate([-7.0, -9.0, -30.0, -40.0])},
          **{f"wheel[{k + 1}].cx": 0.05 for k in range(4)})
    b.init()
    _drive(b, 30, x0=np.array([-7.0, -9.0, -30.0, -40.0]))  # a history of its own
    b.restore(blob, t)
    assert b.get("product") == "TOR-oil" and b.get("track_length") == 300.0
    cont_b = _drive(b, 1000)
    a.close()
    b.close()
    assert cont_a[:, OUT_NAMES.index("wheel[1].mu")].min() < 0.4  # the wheels met TOR-oil
    assert cont_a[-1, OUT_NAMES.index("mass_carried_off")] > 0  # and left the track
    np.testing.assert_array_equal(cont_a, cont_b)


def test_model_keeps_its_own_copy_of_the_parameters():
    # The FMU's setters change the slave's RailParameters in place: the model must
    # compare against (and compute with) the values it was built from.
    p = RailParameters(product="TOR-oil")
    m = RailCoSimulation(p, 2)
    p.product, p.mu_clean = "FM-A", 0.7
    assert m.p.product == "TOR-oil" and m.p.mu_clean == 0.58
    assert m.p != p


# --- 2. a step is atomic ---------------------------------------------------------------------

def _inject(monkeypatch, name, n):
    """A fault at the n-th call of ``name`` as the rail calls it; the wrapper."""
    from torcreep.physics import _scalar

    if name in ("creepage_factor", "pressure_factor"):
        # Eq. 5 and 6 run as tor.py's scalar twins (physics._scalar), which call each
        # other through one shared globals dictionary
        twins = _scalar.consumption_factors.__globals__
        fault = Fault(twins[name], n)
        monkeypatch.setitem(twins, name, fault)
    elif name == "wheel_rail_interaction":  # Eq. 3-9: the scalar twin of tor.interaction_kernel
        fault = Fault(_scalar.interaction, n)
        monkeypatch.setattr(_scalar, "interaction", fault)
    else:
        fault = Fault(getattr(rail, name), n)
        monkeypatch.setattr(rail, name, fault)
    return fault


@pytest.mark.parametrize("name,n", [
    ("wheel_rail_interaction", 3),  # inside _enter, after two interactions were committed
    ("polach_creep_stiffness_scaled", 2),  # computing the outputs, after every interaction
    ("creepage_factor", 2),  # the creepage factor of the second interaction (Eq. 6)
    ("pressure_factor", 4),
])
def test_fault_inside_a_step_leaves_the_state_bit_identical(monkeypatch, name, n):
    m, u = rail_model()
    ref, _ = rail_model()
    for i in range(1, 30):  # onto the film
        u[5] = -1.0 - SPACING + 0.4 * i
        assert m.step(u) == [] and ref.step(u) == []
    u[5] += 12.0  # one long step: every wheel enters several points, one passes x = 0
    assert len(m._events(u[5].tolist())) > 8
    before = m.get_state()
    fault = _inject(monkeypatch, name, n)
    with pytest.raises(RuntimeError, match="^injected fault$"):
        m.step(u)
    assert fault.calls == n  # the fault did happen inside the step
    assert m.get_state() == before  # == on floats: bit-identical (no nan in a state)
    assert m.mass_on_track == math.fsum(before["rail"] + [w[2] for w in before["wheels"]
                                                          if 0 <= w[0] < m.n_points])
    monkeypatch.undo()
    assert m.step(u) == [] and ref.step(u) == []
    assert m.get_state() == ref.get_state()  # as if the fault never happened
    np.testing.assert_array_equal(m.out, ref.out)


@pytest.mark.parametrize("name,n", [("wheel_rail_interaction", 2),
                                    ("polach_creep_stiffness_scaled", 3)])
def test_fault_inside_the_fmu_is_a_discard_with_the_state_unchanged(fmu_path, monkeypatch,
                                                                     name, n):
    # Through fmpy: the FMU's Python shares this process's torcreep (docs/fmu.md,
    # "One Python, one torcreep"), so the fault reaches the instance.
    d = Driver(fmu_path, instance_name="faulty", params=A_PARAMS)
    ref = Driver(fmu_path, instance_name="clean", params=A_PARAMS)
    d.init()
    ref.init()
    slave = next(m for n, m in sys.modules.items() if n.startswith("torcreep_slave_"))
    if slave.RailCoSimulation is not rail.RailCoSimulation:
        pytest.skip("the FMU runs another copy of torcreep than this test")
    _drive(d, 40)
    _drive(ref, 40)
    dt = 1.0  # 12 m: several points per wheel
    d.set_reals(IN_NAMES, _inputs(d.t + dt))
    before = d.serialized_state()
    fault = _inject(monkeypatch, name, n)
    d.log.clear()
    assert d.step(dt) == "discard"
    assert fault.calls == n
    assert any("internal error, step discarded (state unchanged)" in text and
               "injected fault" in text for _, text in d.log), d.log
    assert d.serialized_state() == before  # every variable and the hidden state
    monkeypatch.undo()
    ref.set_reals(IN_NAMES, _inputs(ref.t + dt))
    assert d.step(dt) == "ok" and ref.step(dt) == "ok"
    np.testing.assert_array_equal(_row(d), _row(ref))
    np.testing.assert_array_equal(_drive(d, 200), _drive(ref, 200))
    d.close()
    ref.close()


@pytest.mark.parametrize("name,value,message", [
    ("wheel[1].Q", 1e300,
     "wheel[1].Q = 1e+300 N is outside the accepted range [0, 1e+07] N"),
    ("wheel[2].spin", 1e154,
     "wheel[2].spin = 1e+154 1/m is outside the accepted range [-1000, 1000] 1/m"),
    ("wheel[3].v", 1.7e308,
     "wheel[3].v = 1.7e+308 m/s is outside the accepted range [0, 1000] m/s"),
    ("wheel[4].a", 5e-324,
     "wheel[4].a = 5e-324 m, wheel[4].b = 0.0 m: the host's contact semi-axes must both be "
     "0 (the FMU's own Hertz ellipse) or both in [1e-06, 1] m"),
])
def test_absurd_input_is_a_discard_naming_it_and_changes_nothing(fmu_path, name, value, message):
    # Issue 9, item 4: Q = 1e300 gave Fy = -inf with OK, spin = 1e154 adhesion 1.5e137.
    d = Driver(fmu_path, params=A_PARAMS)
    d.init()
    _drive(d, 20)
    d.set_reals(IN_NAMES, _inputs(d.t + 0.05))
    d.set_named(name, value)
    before = d.serialized_state()
    d.log.clear()
    assert d.step(0.05) == "discard"
    assert [text for status, text in d.log if status == "discard"] == [
        f"t = {d.t:g} s: {message}; step discarded"]
    assert d.serialized_state() == before
    d.close()


def test_output_outside_its_bounds_is_a_discard_naming_the_inputs():
    # A host ellipse of 1 m x 1 m carrying 1e-300 N: Polach's spin formula overflows.
    # Inputs each inside their ranges, so the output check must catch it.
    m, u = rail_model(1)
    before = m.get_state()
    u[0], u[4], u[6], u[7] = 1e-300, 1000.0, 1.0, 1.0
    problems = m.step(u)
    assert len(problems) == 1
    assert problems[0].startswith("wheel[1].Fx = nan and wheel[1].Fy = nan and "
                                  "wheel[1].adhesion = nan")
    assert problems[0].endswith(
        "would leave the declared bounds or be no finite number (the model's numerical range "
        "ends before these inputs: wheel[1].Q = 1e-300 N, wheel[1].v = 10.0 m/s, "
        "wheel[1].cx = 0.02, wheel[1].cy = 0.001, wheel[1].spin = 1000.0 1/m, "
        "wheel[1].a = 1.0 m, wheel[1].b = 1.0 m, wheel[1].y = 0.0 m)")
    assert m.get_state() == before


# --- 3. fuzz: never a non-finite or out-of-bound output with OK ------------------------------

_ABSURD = [5e-324, 2.2250738585072014e-308, 1e-300, 1e-154, 1e154, 1e300, 1.7976931348623157e308]
_EXTREME = {
    "Q": [0.0, -0.0, 5e-324, 1e-300, 1e-154, 1e-6, 1.0, 1e7],
    "v": [0.0, -0.0, 5e-324, 1e-300, 1e3],
    "cx": [0.0, -0.0, 5e-324, -5e-324, 1e-300, 1.0, -1.0],
    "cy": [0.0, -0.0, 5e-324, 1e-154, 1.0, -1.0],
    "spin": [0.0, -0.0, 5e-324, -1e-300, 1e-154, 1e3, -1e3],
    "ab": [1e-6, 1e-3, 1.0],
    "y": [0.0, -0.0, 5e-324, -1.0, 1.0, 0.036, -0.041],
}
_EPISODE_PARAMS = [{}, {"product": "TOR-oil", "track_length": 30.0, "lane_count": 36,
                        "edge_share": 0.3},
                   {"product": "TOR-hybrid", "polach_A": 0.4, "polach_B": 0.6, "dose": 1.0},
                   {"product": "FM-B", "wheel_radius": 0.01, "track_length": 2.0,
                    "ext_drift": 0.3, "lane_count": 7, "lane_width": 0.01, "head_width": 0.07,
                    "edge_share": 1.0}]


def _fuzz_value(rng, pool, typical):
    r = rng.random()
    if r < 0.7:
        return typical()
    if r < 0.99:  # inside the accepted range, at its extremes
        return pool[rng.integers(len(pool))]
    v = _ABSURD[rng.integers(len(_ABSURD))]  # anything finite
    return v if rng.random() < 0.5 else -v


@pytest.mark.slow  # ~8-10 s: in CI's slow run, keeping the default suite under 10 min
def test_fuzz_never_returns_a_bad_output_with_ok(fmu_path):
    # Issue 9: >= 20 000 steps of absurd finite inputs (1e300, 1e154, subnormals,
    # negative zero, huge position jumps), seeded. Every OK step's outputs are
    # finite and inside the bounds the model description declares.
    md = read_model_description(str(fmu_path))
    real_out = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    out_vr = [v.valueReference for v in real_out]
    lo = np.array([float(v.min) if v.min is not None else -np.inf for v in real_out])
    hi = np.array([float(v.max) if v.max is not None else np.inf for v in real_out])
    assert np.isfinite(hi[[v.name == "wheel[1].adhesion" for v in real_out]]).all()
    rng = np.random.default_rng(20260914)
    d = Driver(fmu_path, instance_name="fuzz", logging=False)
    status = {"ok": 0, "discard": 0}
    steps, episode = 22_000, 2_000
    for i in range(steps):
        if i % episode == 0:
            if i:
                d.fmu.reset()
            d.t = 0.0
            d.params = _EPISODE_PARAMS[(i // episode) % len(_EPISODE_PARAMS)]
            d.init()
            x = -1.0 - SPACING
        u = np.empty((4, len(INPUTS)))
        for k in range(4):
            u[k, 0] = _fuzz_value(rng, _EXTREME["Q"], lambda: rng.uniform(0, 2e5))
            u[k, 1] = _fuzz_value(rng, _EXTREME["v"], lambda: rng.uniform(0, 50))
            u[k, 2] = _fuzz_value(rng, _EXTREME["cx"], lambda: rng.uniform(-0.2, 0.2))
            u[k, 3] = _fuzz_value(rng, _EXTREME["cy"], lambda: rng.uniform(-0.05, 0.05))
            u[k, 4] = _fuzz_value(rng, _EXTREME["spin"], lambda: rng.uniform(-5, 5))
            jump = rng.uniform(0, 0.5) if rng.random() < 0.995 else \
                _ABSURD[rng.integers(len(_ABSURD))] * (1 if rng.random() < 0.8 else -1)
            xk = float(x[k]) + jump  # Python floats: an overflow is inf, without a warning
            u[k, 5] = xk if math.isfinite(xk) else math.copysign(_ABSURD[-1], xk)
            if rng.random() < 0.5:
                u[k, 6] = u[k, 7] = 0.0
            else:
                for c in (6, 7):
                    u[k, c] = _fuzz_value(rng, _EXTREME["ab"], lambda: 10 ** rng.uniform(-6, 0))
            u[k, 8] = _fuzz_value(rng, _EXTREME["y"], lambda: rng.uniform(-0.04, 0.04))
        d.set_reals(IN_NAMES, u.ravel())
        s = d.step(0.01)
        status[s] += 1
        if s == "ok":
            x = u[:, 5].copy()
            y = np.array(d.fmu.getReal(out_vr))
            bad = ~(np.isfinite(y) & (y >= lo) & (y <= hi))
            assert not bad.any(), (i, [(v.name, val) for v, val, b in zip(real_out, y, bad) if b],
                                   u.tolist())
            assert d.get("axles_counted") >= 0
    d.close()
    assert status["ok"] + status["discard"] == steps
    assert status["ok"] > 0.5 * steps and status["discard"] > 0.1 * steps  # both were tried


# --- 4. the host's contact ellipse ---------------------------------------------------------------

GEOMETRY = WheelRailGeometry(0.46, 0.30, math.inf, 210e9, 0.3)  # the FMU's defaults


def test_feeding_the_fmus_own_ellipse_back_changes_nothing(fmu_path):
    # a = b = 0 (own Hertz ellipse) and a, b from the library's WheelRailGeometry
    # for each step's load must give bit-identical outputs, interactions included.
    own = Driver(fmu_path, instance_name="own", params=A_PARAMS)
    fed = Driver(fmu_path, instance_name="fed", params=A_PARAMS)
    own.init()
    fed.init()
    rows_own, rows_fed = [], []
    dt = 0.05
    for _ in range(600):
        t = own.t + dt
        plain = np.array(_inputs(t)).reshape(4, len(INPUTS))
        a, b = GEOMETRY.semi_axes(plain[:, 0])
        own.set_reals(IN_NAMES, plain.ravel())
        fed.set_reals(IN_NAMES, _inputs(t, a=a.tolist(), b=b.tolist()))
        assert own.step(dt) == "ok" and fed.step(dt) == "ok"
        rows_own.append(_row(own))
        rows_fed.append(_row(fed))
    own.close()
    fed.close()
    rows_own = np.array(rows_own)
    assert rows_own[:, OUT_NAMES.index("consumed_mass")].max() > 0  # interactions happened
    np.testing.assert_array_equal(rows_own, np.array(rows_fed))


@pytest.mark.parametrize("on_product", [False, True])
def test_flange_like_ellipse_gives_the_librarys_polach_forces(fmu_path, on_product):
    # a/b = 0.2 (a flange contact: short along the rolling direction): the FMU's
    # forces equal torcreep.physics.creep.tor_creep_force with the same ellipse and the
    # FMU's friction to 1e-12 (the same expressions; the tolerance allows for a
    # different but equivalent operation order in the future).
    params = {"product": "FM-A", "polach_A": 0.4, "polach_B": 0.6, "mu_clean": 0.5}
    d = Driver(fmu_path, params=params)
    d.init()
    if on_product:  # wheel 1 onto the film, then hold it there
        for i in range(1, 12):
            d.set_named("wheel[1].x", -1.0 + 0.5 * i)
            d.set_named("wheel[1].cx", 0.01)
            assert d.step(0.05) == "ok"
    polach = PolachParameters(0.5, 0.85, 0.85, 0.4, 0.6)
    a, b = 2e-3, 1e-2
    checked = 0
    for Q in (20e3, 110e3):
        for v in (5.0, 30.0):
            for cx, cy, spin in [(0.002, 0.001, 0.5), (-0.03, 0.01, -2.0), (0.2, -0.05, 10.0),
                                 (1e-5, 0.0, 40.0), (0.0, 0.004, 0.0)]:
                d.set(**{"wheel[1].Q": Q, "wheel[1].v": v, "wheel[1].cx": cx,
                         "wheel[1].cy": cy, "wheel[1].spin": spin, "wheel[1].a": a,
                         "wheel[1].b": b})
                assert d.step(0.05) == "ok"
                Fx, Fy, mu = d.outputs(["wheel[1].Fx", "wheel[1].Fy", "wheel[1].mu"])
                assert (mu < 0.4) == on_product
                ref = tor_creep_force(Q, v, cx, cy, spin, mu, a, b, 210e9, 0.3, polach)
                np.testing.assert_allclose([Fx, Fy], ref, rtol=1e-12, atol=1e-9)
                checked += 1
    d.close()
    assert checked == 20


def test_host_ellipse_sets_the_mean_pressure_of_consumption(fmu_path):
    # The first interaction after the applicator (rail: the band mass, wheel: none,
    # N = 1) with p_m = Q/(pi a b) of the host's ellipse in Eq. 5: R11 evaluated by
    # the library's wheel_rail_interaction (the FMU must feed it the host's p_m).
    Q, a, b, cx, cy = 90e3, 3e-3, 6e-3, 0.02, 0.003
    d = Driver(fmu_path, params={"product": "FM-A", "dose": 2e-4})
    d.set(**{"wheel[1].Q": Q, "wheel[1].cx": cx, "wheel[1].cy": cy, "wheel[1].a": a,
             "wheel[1].b": b})
    d.init()
    d.set_named("wheel[1].x", 0.5)  # enters point 0, past the applicator
    assert d.step(0.1) == "ok"
    m_rail, m_wheel, mu = d.outputs(["wheel[1].m_rail", "wheel[1].m_wheel", "wheel[1].mu"])
    d.close()
    product = torcreep.get_product("FM-A")
    band = 2e-4
    p_host = Q / (math.pi * a * b)
    r, w, _, mu_ref = wheel_rail_interaction(band, 0.0, 1.0, band, product, 0.58,
                                             pressure_factor(p_host, product.kp),
                                             creepage_factor(cx, cy, product.kc))
    np.testing.assert_allclose([m_rail, m_wheel, mu], [r, w, mu_ref], rtol=1e-15)
    # and it matters: the FMU's own Hertz ellipse has another mean pressure
    a0, b0 = GEOMETRY.semi_axes(Q)
    r0 = wheel_rail_interaction(band, 0.0, 1.0, band, product, 0.58,
                                pressure_factor(Q / (math.pi * a0 * b0), product.kp),
                                creepage_factor(cx, cy, product.kc))[0]
    assert abs(r0 - r) > 1e-3 * r


# --- 5. creep stiffness outputs ----------------------------------------------------------------

WORKING_POINTS = [
    # (Q, v, cx, cy, spin, a, b): linear range, saturation, full slip, spin, flange ellipse
    (80e3, 10.0, 0.0005, 0.0002, 0.05, 0.0, 0.0),
    (80e3, 10.0, 0.004, 0.001, 0.2, 0.0, 0.0),
    (80e3, 25.0, 0.03, -0.004, 0.6, 0.0, 0.0),
    (120e3, 5.0, -0.15, 0.02, -1.5, 0.0, 0.0),
    (60e3, 10.0, -0.002, 0.005, 3.0, 0.0, 0.0),
    (60e3, 20.0, 0.01, 0.002, 1.0, 2e-3, 1e-2),
]


@pytest.mark.parametrize("point", WORKING_POINTS)
@pytest.mark.parametrize("on_product", [False, True])
def test_stiffness_outputs_equal_central_differences_of_the_fmus_forces(fmu_path, point,
                                                                        on_product):
    # Issue 9, item 5: dF/dq from the FMU against central differences of the FMU's
    # own Fx, Fy: restore the state, step with q +- h, restore again. The position
    # is held, so the friction stays latched. Tolerance 1e-6 relative to the
    # largest entry of the same column (same unit); h = 1e-6 |q| keeps truncation
    # (h^2 F''') and round-off (eps |F| / h) both far below it.
    Q, v, cx, cy, spin, a, b = point
    d = Driver(fmu_path, params={"product": "TOR-hybrid", "polach_A": 0.5, "polach_B": 0.4})
    d.init()
    if on_product:
        for i in range(1, 12):
            d.set(**{"wheel[1].x": -1.0 + 0.5 * i, "wheel[1].cx": 0.01})
            assert d.step(0.05) == "ok"
    q = {"cx": cx, "cy": cy, "spin": spin}
    base = {"wheel[1].Q": Q, "wheel[1].v": v, "wheel[1].a": a, "wheel[1].b": b}
    blob, t = d.serialized_state(), d.t

    def forces(**change):
        d.restore(blob, t)
        d.set(**base, **{f"wheel[1].{n}": change.get(n, val) for n, val in q.items()})
        assert d.step(0.05) == "ok"
        return d.outputs(["wheel[1].Fx", "wheel[1].Fy", "wheel[1].mu"] +
                         [f"wheel[1].{n}" for n in STIFF])

    y = forces()
    assert (y[2] < 0.5) == on_product  # friction with product, latched
    J = {"cx": y[[3, 5]], "cy": y[[4, 6]], "spin": y[[7, 8]]}  # (dFx/dq, dFy/dq)
    for n, val in q.items():
        h = 1e-6 * abs(val)
        fd = (forces(**{n: val + h})[:2] - forces(**{n: val - h})[:2]) / (2 * h)
        scale = np.max(np.abs(J[n]))
        assert scale > 0
        np.testing.assert_allclose(J[n], fd, rtol=0, atol=1e-6 * scale, err_msg=n)
    d.close()


def test_stiffness_is_the_librarys_jacobian_scaled_by_the_friction():
    # The FMU's stiffness is torcreep.physics.creep.tor_creep_force_jacobian at the wheel's
    # friction (Eq. 2 scales every entry by mu/mu_clean); same expressions: <= 1e-15.
    m, u = rail_model(1)
    for i in range(1, 12):
        u[5] = -1.0 + 0.5 * i
        assert m.step(u) == []
    mu = m.out[2][0]
    assert mu < 0.5
    u[2], u[3], u[4] = 0.012, -0.003, 0.7
    assert m.step(u) == []
    a, b = GEOMETRY.semi_axes(80e3)
    ref = tor_creep_force_jacobian(80e3, 10.0, 0.012, -0.003, 0.7, mu, a, b, 210e9, 0.3,
                                   m.polach)
    got = [m.out[OUTPUTS.index(o)][0] for o in OUTPUTS if o[0] in ("Fx", "Fy") + STIFF]
    np.testing.assert_allclose(got, list(ref), rtol=1e-15, atol=0)


# --- 6. model description: dependencies, bounds, GUID -----------------------------------------------

def test_outputs_list_their_true_dependencies(fmu_path):
    md = read_model_description(str(fmu_path))
    deps = {u.variable.name: sorted(v.name for v in u.dependencies) for u in md.outputs}
    assert set(deps) == {v.name for v in md.modelVariables if v.causality == "output"}
    for name, got in deps.items():
        assert got == sorted(output_dependencies(name, 4)), name
    # spelled out once, by hand: the force of wheel 1 on its own speed and spin, not
    # on another wheel's; the friction not on any speed or spin; the applicator count
    # on the positions only
    assert {"wheel[1].v", "wheel[1].spin", "wheel[1].a", "wheel[3].x", "wheel[2].Q"} <= \
        set(deps["wheel[1].Fx"])
    assert "wheel[2].v" not in deps["wheel[1].Fx"] and "wheel[2].spin" not in deps["wheel[1].Fx"]
    assert not any(n.endswith((".v", ".spin")) for n in deps["wheel[2].mu"])
    assert deps["applied_mass"] == [f"wheel[{k}].x" for k in range(1, 5)]
    assert deps["axles_counted"] == deps["applied_mass"]
    assert set(deps["wheel[4].dFy_dspin"]) == set(deps["wheel[4].Fy"])


def _low_tor_catalogue(tmp_path):
    # a product whose mu_TOR (0.005) lets mu_clean reach its declared minimum 0.01
    text = builtin_catalogue_path().read_text()
    block = text[text.index('[products."FM-A"]'):]
    block = block[:block.index("\n[products.", 1)] if "\n[products." in block[1:] else block
    block = block.replace('[products."FM-A"]', '[products."LOW"]').replace(
        "mu_TOR = 0.15", "mu_TOR = 0.005")
    f = tmp_path / "low.toml"
    f.write_text(text + "\n" + block)
    return str(f)


def test_declared_parameter_bounds_are_exactly_what_is_accepted(fmu_path, tmp_path):
    # Every declared min and max is accepted by the model (with companions that
    # make it feasible), and the next representable value beyond it is refused
    # with a message naming the parameter.
    md = read_model_description(str(fmu_path))
    companions = {"track_length": {"wheel_radius": 0.01},
                  "mu_clean": {"product": "LOW", "catalogue_file": _low_tor_catalogue(tmp_path)},
                  "ext_drift": {"mu_clean": 0.58},
                  "lane_count": {"lane_width": 1e-5},  # 1000 lanes of 10 um fit on the head
                  "edge_share": {"lane_count": 1},  # edge_share > 0 needs lanes (review M3)
                  # Polach's kS <= kA (issue 23): each at its bounds with a partner that allows it
                  "polach_kA": {"polach_kS": 1e-6}, "polach_kS": {"polach_kA": 1.0}}
    checked = 0
    for v in md.modelVariables:
        if v.causality != "parameter" or v.type == "String":
            continue
        assert v.min is not None, v.name  # every numeric parameter has a bound
        for attr, toward in (("min", -math.inf), ("max", math.inf)):
            text = getattr(v, attr)
            if text is None:
                continue
            bound = int(text) if v.type == "Integer" else float(text)
            assert bound == PARAMETER_RANGES[v.name][0 if attr == "min" else 1]
            extra = dict(companions.get(v.name, {}))
            if v.name.startswith("ext_exp_"):  # both negative (Eq. 5, 6) or both >= 0
                partner = "ext_exp_creepage" if v.name == "ext_exp_pressure" else "ext_exp_pressure"
                extra[partner] = -1.0 if attr == "min" else 1.0
            if v.name == "ext_drift" and attr == "min":
                extra["mu_clean"] = 1.5  # 1.5 - 1 stays above mu_TOR
            if v.name == "ext_drift" and attr == "max":
                extra["mu_clean"] = 1.0  # 1 + 1 = 2 at most
            ok = dataclasses.replace(RailParameters(), **extra, **{v.name: bound})
            RailCoSimulation(ok, 1)  # accepted
            beyond = bound + (1 if toward > 0 else -1) if v.type == "Integer" else \
                math.nextafter(bound, toward)
            bad = dataclasses.replace(RailParameters(), **extra, **{v.name: beyond})
            with pytest.raises(ValueError, match=rf"^{v.name} = "):
                RailCoSimulation(bad, 1)
            checked += 1
    assert checked >= 40


def test_cross_parameter_rules_name_the_parameters():
    with pytest.raises(ValueError, match=r"^mu_clean \+ ext_drift = 2\.08 is outside the "
                                         r"accepted range \(0\.15, 2\]$"):
        RailCoSimulation(RailParameters(ext_drift=1.0, mu_clean=1.08), 1)
    with pytest.raises(ValueError, match=r"^track_length = 1\.0 is outside the accepted range"):
        RailCoSimulation(RailParameters(track_length=1.0), 1)


def test_declared_input_bounds_are_what_is_accepted():
    m, u = rail_model(1)
    for name, (lo, hi) in INPUT_RANGES.items():
        r = [n for n, _, _ in INPUTS].index(name)
        for bound, toward in ((lo, -math.inf), (hi, math.inf)):
            if bound is None:
                continue
            w = u.copy()
            if name in ("a", "b"):  # both semi-axes or none
                w[6] = w[7] = bound if bound > 0 else 0.0
            w[r] = bound
            w[5] = m.wheels[0].x
            assert m.check_inputs(w) == [], (name, bound)
            w[r] = math.nextafter(bound, toward)
            assert m.check_inputs(w), (name, w[r])
    w = u.copy()
    w[6], w[7] = 1e-6, 1.0  # the smallest accepted semi-axis
    w[5] = m.wheels[0].x
    assert m.check_inputs(w) == []
    w[6] = math.nextafter(1e-6, 0.0)
    assert m.check_inputs(w)


def _guid(path):
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml")).get("guid")


def test_two_builds_of_the_same_source_have_the_same_guid(fmu_path, tmp_path):
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    try:
        import build_fmu
    finally:
        sys.path.pop(0)

    again = build_fmu.build(4, tmp_path / "again.fmu")
    two = build_fmu.build(2, tmp_path / "two.fmu")
    g = _guid(fmu_path)
    assert g == _guid(again)
    assert g != _guid(two)  # another interface, another GUID
    assert len(g) == 38 and g[0] == "{" and g[-1] == "}"
    import uuid

    assert uuid.UUID(g).version == 5


# --- 7. the ledger: an exact running sum ----------------------------------------------------------

def test_mass_on_track_is_the_exact_sum_after_a_long_run():
    # mass_on_track is kept incrementally (each interaction books its changes in an
    # exact floating-point expansion, O(1)); after thousands of interactions it must
    # equal math.fsum of the rail and the wheels on the track exactly (the
    # expansion is exact, so == rather than a tolerance), and the ledger closes to
    # round-off of the running totals (1e-12).
    params = RailParameters(product="FM-A", apply_every=1, track_length=150.0,
                            preceding_axles=8)
    m = RailCoSimulation(params, 4)
    u = np.zeros((len(INPUTS), 4))
    u[0], u[1], u[2] = 80e3, 10.0, 0.03
    u[5] = -1.0 - SPACING
    m.place(u)
    interactions = 0
    for vehicle in range(30):
        x0 = -1.0 - SPACING
        if vehicle:  # the next vehicle: a fresh rail model would forget the film,
            # so run the same wheels again from upstream through a restored state
            s = m.get_state()
            assert all(w[0] == m.n_points and w[2] == 0.0 for w in s["wheels"])  # all gone
            for k, w in enumerate(s["wheels"]):
                w[0], w[1], w[2] = -1, -30.0 - SPACING[k], 0.0
            m.set_state(s)
            x0 = -30.0 - SPACING
        for i in range(1, 300):  # every wheel leaves the 150 m track
            u[5] = x0 + 0.7 * i
            interactions += len(m._events(u[5].tolist()))
            assert m.step(u) == []
            if i % 37 == 0:
                on_wheels = [w.m for w in m.wheels if 0 <= w.point < m.n_points]
                assert m.mass_on_track == math.fsum(m.rail + on_wheels)
                assert len(m._mass_parts) <= rail._MASS_TERMS + 2  # bounded: a read costs O(1)
    assert interactions > 5000
    total = m.mass_on_track + m.consumed + m.carried_off
    assert total == pytest.approx(m.applied, rel=1e-12)


def test_fmu_mass_on_track_equals_the_sum_of_its_serialized_state(fmu_path):
    d = Driver(fmu_path, params=A_PARAMS)
    d.init()
    _drive(d, 500)
    s = _state_of(d)
    n = len(s["rail"])
    assert d.get("mass_on_track") == math.fsum(s["rail"] + [w[2] for w in s["wheels"]
                                                             if 0 <= w[0] < n])
    d.close()


def test_outputs_keep_their_declared_bounds_at_the_adhesion_limit():
    # ADHESION_MAX is a bound (docs/fmu.md), not a typical value. kS > kA (whose curve
    # rises above mu Q) is refused now (issue 23), so the case above mu Q is Polach's
    # spin term, which has no kA/kS reduction: at mu_clean = 2, kA = kS = 0.1 and a host
    # ellipse of 20 x 5 mm (a/b = 4), with cy and spin driving Fy opposite ways, it adds
    # to the reduced creep force and the adhesion exceeds 2 (mu, and the old declared
    # max; measured 2.75 at cy 0.01, spin -1 1/m), but stays below the bound.
    m = RailCoSimulation(RailParameters(mu_clean=2.0, polach_kA=0.1, polach_kS=0.1), 1)
    u = np.zeros((len(INPUTS), 1))
    u[0], u[5], u[6], u[7] = 80e3, -1.0, 0.02, 0.005
    m.place(u)
    worst = 0.0
    for cx in (0.0, 1e-4, 1e-3, 1e-2, 0.1, 1.0):
        for cy in (1e-3, 1e-2, 0.1, 1.0):
            for spin in (0.0, -0.3, -1.0, -3.0, 30.0, -1000.0):
                u[2], u[3], u[4] = cx, cy, spin
                assert m.step(u) == []
                worst = max(worst, m.out[3][0])
    assert 2.5 < worst <= ADHESION_MAX
