"""Lanes in the TorCreep FMU (issue 10): wheel[k].y through a curve gives the field
simulator's lane run; a hand-checked interaction; reduction, atomic step, state, ledger."""

import json
import math
import re
import sys
import warnings
from dataclasses import replace

import numpy as np
import pytest
from fmpy import read_model_description

import torcreep
import torcreep.sim.rail as rail
from fmu_driver import Driver
from rail_faults import Fault, rail_model
from torcreep.physics.creep import WheelRailGeometry
from torcreep.physics.tor import creepage_factor, pressure_factor, wheel_rail_interaction
from torcreep.sim.field import Applicator, FieldScenario, Traffic
from torcreep.sim.lateral import Lanes, Segment, TrackLayout, simulate_lanes_reference
from torcreep.sim.rail import INPUTS, RailCoSimulation, RailParameters

FMA = torcreep.get_product("FM-A")
SPACING = np.array([0.0, 2.5, 17.5, 20.0])  # two bogies [m]
DX = 2 * np.pi * 0.46  # track point spacing of the default wheel [m]
Y = [n for n, _, _ in INPUTS].index("y")
# tangent, transition, right-hand curve on the simulated (left = high) rail with sway,
# per-pass wander: the band moves across the lanes from pass to pass and along the track
CURVE = TrackLayout(segments=(Segment("tangent", 20.0), Segment("transition", 15.0),
                              Segment("curve", 100.0, radius=300.0, direction="right",
                                      sway=4e-3, sway_wavelength=20.0)),
                    wander=3e-3, seed=4)
# the band leaves the lanes at the applicator for passes 1 and 3 (uniform wander around
# 30 mm: 42.3 and 43.2 mm, b = 5.0 mm, beyond the 36 mm edge), not for passes 2 and 4,
# and comes onto the head through the transition (tests/test_lanes.py's OFF)
OFF = TrackLayout(segments=(Segment("tangent", 10.0, y=0.03), Segment("transition", 15.0),
                            Segment("curve", 100.0, radius=300.0, direction="right",
                                    y_high=-0.01, sway=6e-3, sway_wavelength=20.0)),
                  wander=8e-3, wander_kind="uniform", seed=4)


def _quiet(fn, *a, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", torcreep.CalibrationRangeWarning)
        return fn(*a, **kw)


def _band(layout, sc, passes):
    """Band centre [m] of each pass (rows) at each track point (columns), as the field
    simulator samples it: layout + wander + sway, from the layout's public methods."""
    y0, yp = layout.band_position(sc.x), layout.offsets(passes)
    amp, ang, ph = layout.sway_amplitude(sc.x), layout.sway_angle(sc.x), layout.phases(passes)
    return y0[None, :] + yp[:, None] + amp[None, :] * np.sin(ang[None, :] + ph[:, None])


def _drive_lanes(fmu_path, params, band, v=10.0, cx=0.05, dt=0.05, length=100.0, first=0):
    """Drive 4 wheels over the track; wheel k's y is the band of its pass (first + k) at the
    point it is in. Records, per wheel and point it entered, mu / m_rail / m_wheel and the
    per-lane rail and wheel masses from the FMU's serialized state."""
    d = Driver(fmu_path, params=params)
    x0 = -1.0 - SPACING
    d.set(**{f"wheel[{k + 1}].x": x0[k] for k in range(4)},
          **{f"wheel[{k + 1}].cx": cx for k in range(4)},
          **{f"wheel[{k + 1}].v": v for k in range(4)})
    d.init()
    n = band.shape[1]
    names = [f"wheel[{k + 1}].{q}" for k in range(4) for q in ("mu", "m_rail", "m_wheel")]
    seen = [dict() for _ in range(4)]
    points = [-2] * 4
    t = 0.0
    while t < (length + 25.0) / v:
        t += dt
        x = x0 + v * t
        pt = [min(int(xk // DX), n - 1) if 0 <= xk <= length else -1 for xk in x]
        d.set(**{f"wheel[{k + 1}].x": x[k] for k in range(4)},
              **{f"wheel[{k + 1}].y": band[first + k, pt[k]] if pt[k] >= 0 else 0.0
                 for k in range(4)})
        assert d.step(dt) == "ok", d.log[-3:]
        entered = [k for k in range(4) if pt[k] >= 0 and pt[k] != points[k]]
        if entered:
            y = d.outputs(names).reshape(4, 3)
            lanes = json.loads(d.serialized_state().decode())["__model__"].get("lanes")
            for k in entered:
                seen[k][pt[k]] = (y[k], np.array(lanes["rail"][pt[k]] if lanes else 0.0),
                                  np.array(lanes["wheels"][k] if lanes else 0.0))
        points = pt
    state = json.loads(d.serialized_state().decode())["__model__"]
    ledger = {q: d.get(q) for q in ("applied_mass", "consumed_mass", "mass_on_track",
                                     "mass_carried_off")}
    d.close()
    assert all(len(s) == n for s in seen)
    prof = [dict(out=np.array([s[i][0] for i in range(n)]),
                 rail=np.array([s[i][1] for i in range(n)]),
                 wheel=np.array([s[i][2] for i in range(n)])) for s in seen]
    return prof, state, ledger


# --- 1. the field simulator's lane run --------------------------------------------------------

@pytest.mark.parametrize("layout, edge, drift", [("curve", 0.0, 0.0), ("curve", 0.15, 0.0),
                                                  ("off", 0.0, 0.0), ("off", 0.15, 0.0),
                                                  ("curve", 0.15, 0.1), ("off", 0.0, -0.1)])
def test_fmu_y_through_a_curve_gives_the_field_simulators_lane_profiles(fmu_path, edge, layout,
                                                                        drift):
    # Issue 10: wheel[k].y driven through a curve (layout + wander + sway, sampled per
    # axle passage and track point as the field simulator does) gives the reference lane
    # run's friction and per-lane rail and wheel masses at every point, and its final
    # rail, to <= 1e-9 (the same steps in the same order, the FMU's on the scalar twins
    # of the lane functions: round-off of the shares' sum and of exp, ~1e-16; the
    # tolerance also leaves room for the FMU's own Hertz ellipse and factors, which equal
    # the field simulator's to ~1e-16). "off": the band leaves the lanes at two of the four
    # applications; both put that product into the outer lane on its side
    # (sim.lateral.application_shares), so the field simulator's ledger closes as the
    # FMU's does and the two still agree. drift: the clean_friction_drift extension over 3
    # axles (FMU ext_drift, axle k = pass k; field mu_clean_drift over the pass count):
    # both apply it to the lanes' friction (review H1; the field lanes ignored it before).
    length = 100.0
    params = {"product": "FM-A", "dose": 2e-4, "apply_every": 1, "track_length": length,
              "lane_count": 36, "edge_share": edge}
    sc = FieldScenario(FMA, Applicator(2e-4, every=1), Traffic(4, Q=80e3, v=10.0, cx=0.05),
                       length)
    if drift:
        params |= {"ext_drift": drift, "ext_drift_axles": 3.0}
        sc = replace(sc, mu_clean_drift=(drift, 3.0))
    lay = {"curve": CURVE, "off": OFF}[layout]
    band = _band(lay, sc, 4)
    assert np.ptp(band) > 0.02  # the band really crosses many 2 mm lanes
    prof, state, ledger = _drive_lanes(fmu_path, params, band, length=length)
    ref = _quiet(simulate_lanes_reference, sc, Lanes(edge_share=edge, layout=lay),
                 keep="all")
    if layout == "off":  # patches at x_0 off every lane (|y| - b >= 36 mm), passes 1 and 3
        b = sc.geometry.semi_axes(80e3)[1]
        assert (np.abs(band[:, 0]) - b >= 0.036).tolist() == [True, False, True, False]
        assert ref.m_rail[0, 0, 35] == 2e-4  # pass 1's application on the outer lane
        assert ref.ledger["closure_rel"] <= 1e-13  # (it was 0.5 before the rule)
    scale = 2e-4  # the band mass [kg]
    for k in range(4):
        np.testing.assert_allclose(prof[k]["out"][:, 0], ref.mu[k], rtol=1e-9, atol=0)
        assert np.max(np.abs(prof[k]["rail"] - ref.m_rail[k])) <= 1e-9 * scale
        assert np.max(np.abs(prof[k]["wheel"] - ref.m_wheel[k])) <= 1e-9 * scale
        np.testing.assert_allclose(prof[k]["out"][:, 1], ref.m_rail[k].sum(-1), rtol=1e-9,
                                   atol=1e-9 * scale)
        np.testing.assert_allclose(prof[k]["out"][:, 2], ref.m_wheel[k].sum(-1), rtol=1e-9,
                                   atol=1e-9 * scale)
    assert np.max(np.abs(np.array(state["lanes"]["rail"]) - ref.rail_final)) <= 1e-9 * scale
    assert ref.mu.min() < 0.5 and np.count_nonzero(ref.rail_final.sum(0)) >= 8  # many lanes
    assert ledger["consumed_mass"] == pytest.approx(ref.ledger["consumed_kg"], rel=1e-9)
    assert ledger["mass_carried_off"] == pytest.approx(ref.ledger["carried_off_kg"], rel=1e-9)
    total = ledger["mass_on_track"] + ledger["consumed_mass"] + ledger["mass_carried_off"]
    assert total == pytest.approx(ledger["applied_mass"], rel=1e-12)


def test_fmu_lanes_with_preconditioning_at_y0_reduce_to_the_one_lane_fmu(fmu_path):
    # Lanes on, every band at y = 0 (the pre-conditioning traffic too): every product lane
    # is covered at a fixed position, so the FMU reduces to its one-lane model (issue 10's
    # reduction, 1e-12 of the band mass and of mu) and equals the field simulator's lane
    # run of the same passes.
    base = {"product": "FM-A", "dose": 2e-4, "apply_every": 2, "track_length": 60.0,
            "preceding_axles": 6}
    sc = FieldScenario(FMA, Applicator(2e-4, every=2), Traffic(10, Q=80e3, v=10.0, cx=0.05),
                       60.0)
    band = np.zeros((10, sc.n_points))
    lanes, _, _ = _drive_lanes(fmu_path, {**base, "lane_count": 36}, band, length=60.0, first=6)
    one, _, _ = _drive_lanes(fmu_path, {**base, "lane_count": 0}, band, length=60.0, first=6)
    ref = _quiet(simulate_lanes_reference, sc, Lanes(), keep=[7, 8, 9, 10])
    for k in range(4):
        assert np.max(np.abs(lanes[k]["out"][:, 0] - one[k]["out"][:, 0])) <= 1e-12
        assert np.max(np.abs(lanes[k]["out"][:, 1:] - one[k]["out"][:, 1:])) <= 1e-12 * 2e-4
        np.testing.assert_allclose(lanes[k]["out"][:, 0], ref.mu[k], rtol=1e-9)
        assert np.max(np.abs(lanes[k]["rail"] - ref.m_rail[k])) <= 1e-9 * 2e-4


# --- 2. one interaction by hand ------------------------------------------------------------------

def _G(u):
    # primitive of the Hertz line load 3/4 (1 - u^2), clipped to [-1, 1] (docs/model.md 8)
    u = min(max(u, -1.0), 1.0)
    return 0.75 * (u - u ** 3 / 3.0)


def _hand_shares(y, b, edges):
    s = [_G((edges[m + 1] - y) / b) - _G((edges[m] - y) / b) for m in range(len(edges) - 1)]
    return np.array(s) / sum(s)


def test_two_wheels_at_different_y_on_the_first_point_by_hand():
    # Wheel 1 at y = 3 mm, wheel 2 at y = -4 mm, both get an application (0.02 g) and meet
    # point 0. Wheel 2 finds the rail lanes out of proportion to its own shares: each
    # covered lane l is Eq. 3-9 (wheel_rail_interaction) at the masses m_l / s_l, scaled
    # back by s_l; friction sum s_l mu_l (docs/model.md 8). The arithmetic is written out
    # here from the shares' formula; the rail model must agree to round-off (1e-15 rel).
    band = 2e-5  # small enough that Eq. 4's m_c = min(m, kx) does not saturate
    m = RailCoSimulation(RailParameters(product="FM-A", dose=band, lane_count=36), 2)
    u = np.zeros((len(INPUTS), 2))
    u[0], u[1], u[2], u[3] = 80e3, 10.0, 0.02, 0.001
    u[5] = [-1.0, -3.5]
    u[Y] = [3e-3, -4e-3]
    m.place(u)
    u[5] = [0.5, -3.5]
    assert m.step(u) == []  # wheel 1 enters point 0
    u[5] = [2.0, 0.5]
    assert m.step(u) == []  # wheel 2 enters point 0 (wheel 1 is still in it)
    edges = (np.arange(37) - 18) * 2e-3  # 36 lanes of 2 mm centred on the head
    a, b = WheelRailGeometry(0.46, 0.30, math.inf, 210e9, 0.3).semi_axes(80e3)
    f_p = pressure_factor(80e3 / (math.pi * a * b), FMA.kp)
    f_c = creepage_factor(0.02, 0.001, FMA.kc)
    rail_l = np.zeros(36)
    mus, wheels = [], []
    for y in (3e-3, -4e-3):
        s = _hand_shares(y, float(b), edges)
        rail_l = rail_l + band * s  # the application before this axle, by its shares
        w_l, mu = np.zeros(36), 0.0
        for lane in np.flatnonzero(s):
            r1, w1, _, mu1 = wheel_rail_interaction(rail_l[lane] / s[lane], 0.0, 1.0, band, FMA,
                                                    0.58, f_p, f_c)
            rail_l[lane], w_l[lane] = r1 * s[lane], w1 * s[lane]
            mu += s[lane] * mu1
        mus.append(mu)
        wheels.append(w_l)
    np.testing.assert_allclose(m._lanes.rail[0], rail_l, rtol=1e-15, atol=1e-15 * band)
    np.testing.assert_allclose(m.wheels[1].lanes, wheels[1], rtol=1e-14, atol=1e-15 * band)
    np.testing.assert_allclose([m.out[2][0], m.out[2][1]], mus, rtol=1e-14)
    assert m.out[4][1] == pytest.approx(rail_l.sum(), rel=1e-14)  # m_rail: all lanes
    # not the one-lane answer: lanes out of proportion to wheel 2's shares change it
    one = RailCoSimulation(RailParameters(product="FM-A", dose=band), 2)
    u[5] = [-1.0, -3.5]
    one.place(u)
    for xs in ([0.5, -3.5], [2.0, 0.5]):
        u[5] = xs
        assert one.step(u) == []
    assert abs(one.out[2][1] - mus[1]) > 0.01  # measured 0.520 (lanes) against 0.493


# --- 3. reduction and y without lanes ---------------------------------------------------------

def _drive_model(m, n, seed=3, y_amp=0.0, Q_amp=1e4, dt=0.05, v=12.0, x0=-1.0 - SPACING):
    rng = np.random.default_rng(seed)
    u = np.zeros((len(INPUTS), 4))
    u[1], u[5] = v, x0
    rows = []
    for i in range(n):
        t = dt * (i + 1)
        u[0] = 80e3 + Q_amp * np.sin(0.7 * t + np.arange(4))
        u[2] = 0.02 + 0.01 * np.sin(0.5 * t + 0.3 * np.arange(4))
        u[3] = 0.002
        u[5] = x0 + v * t
        u[Y] = y_amp * rng.uniform(-1, 1, 4)
        assert m.step(u) == []
        rows.append(np.concatenate([np.ravel(m.out), [m.mass_on_track, m.consumed]]))
    return np.array(rows)


def test_without_lanes_y_does_not_act():
    # lane_count = 0 (the default): the report's one-lane model; y is checked, not used
    p = RailParameters(product="TOR-oil", apply_every=2, track_length=80.0)
    still, moved = RailCoSimulation(p, 4), RailCoSimulation(p, 4)
    u = np.zeros((len(INPUTS), 4))
    u[0], u[5] = 80e3, -1.0 - SPACING
    still.place(u)
    moved.place(u)
    np.testing.assert_array_equal(_drive_model(still, 600), _drive_model(moved, 600, y_amp=0.03))


def test_lanes_at_y0_reduce_to_the_one_lane_model():
    # Issue 10's reduction: a fixed position with every product lane covered gives the
    # report's model to <= 1e-12 (mu; masses relative to the band mass 2e-4 kg). Every
    # wheel with the same load (the pre-conditioning's 80 kN): the same patch half-width
    # b, so the lane masses stay in proportion to the shares. (A wheel with another load
    # has another b and meets lanes out of proportion: then the lanes differ, as they
    # should.)
    one = RailCoSimulation(RailParameters(product="TOR-oil", apply_every=2, track_length=80.0,
                                          preceding_axles=3), 4)
    lanes = RailCoSimulation(RailParameters(product="TOR-oil", apply_every=2,
                                            track_length=80.0, preceding_axles=3,
                                            lane_count=36), 4)
    u = np.zeros((len(INPUTS), 4))
    u[0], u[5] = 80e3, -1.0 - SPACING
    one.place(u)
    lanes.place(u)
    a, b = _drive_model(one, 700, Q_amp=0.0), _drive_model(lanes, 700, Q_amp=0.0)
    scale = np.maximum(np.abs(a).max(axis=0), 2e-4)
    assert np.max(np.abs(a - b) / scale) <= 1e-12
    assert a[:, 2 * 4].min() < 0.5  # wheel 1 met the product (mu row)


# --- 4. atomic step, state ----------------------------------------------------------------------

def _lane_model(edge=0.2):
    return rail_model(4, lane_count=36, edge_share=edge)


@pytest.mark.parametrize("name,n", [("lane_interaction", 3), ("lane_shares", 5),
                                    ("polach_creep_stiffness_scaled", 2)])
def test_fault_inside_a_lane_step_leaves_the_state_bit_identical(monkeypatch, name, n):
    # the lane step's scalar twins (torcreep.physics._scalar, called through rail.scalar)
    # and the force computation
    where = rail.scalar if name.startswith("lane_") else rail
    m, u = _lane_model()
    ref, _ = _lane_model()
    for i in range(1, 30):
        u[5] = -1.0 - SPACING + 0.4 * i
        u[Y] = 0.004 * np.sin(i + np.arange(4))
        assert m.step(u) == [] and ref.step(u) == []
    u[5] += 12.0  # several points per wheel, one wheel passes the applicator
    u[Y] = [0.01, -0.006, 0.002, 0.0]
    before = m.get_state()
    parts = m.mass_on_track
    monkeypatch.setattr(where, name, Fault(getattr(where, name), n))
    with pytest.raises(RuntimeError, match="^injected fault$"):
        m.step(u)
    assert getattr(where, name).calls == n
    assert m.get_state() == before  # lanes included: bit-identical
    assert m.mass_on_track == parts
    monkeypatch.undo()
    assert m.step(u) == [] and ref.step(u) == []
    assert m.get_state() == ref.get_state()


def test_lane_state_restores_into_an_instance_with_other_parameters(fmu_path):
    # A lane state serialized from one instance and restored into one initialised with
    # other parameters (no lanes, another product and track) continues bit-identically.
    params = {"product": "FM-A", "apply_every": 2, "lane_count": 36, "edge_share": 0.1}
    names = [f"wheel[{k}].{q}" for k in range(1, 5) for q, _, _ in INPUTS]
    outs = [f"wheel[{k}].{q}" for k in range(1, 5) for q in ("mu", "Fx", "m_rail", "m_wheel")] \
        + ["mass_on_track", "consumed_mass", "mass_carried_off"]

    def drive(d, n, dt=0.05):
        rows = []
        for _ in range(n):
            t = d.t + dt
            vals = []
            for k in range(4):
                vals += [80e3, 12.0, 0.02 + 0.01 * math.sin(t + k), 0.002, 0.1,
                         -1.0 - SPACING[k] + 12.0 * t, 0.0, 0.0, 0.008 * math.sin(0.9 * t + k)]
            d.set_reals(names, vals)
            assert d.step(dt) == "ok"
            rows.append(d.outputs(outs))
        return np.array(rows)

    a = Driver(fmu_path, instance_name="lanes", params=params)
    a.init()
    drive(a, 120)
    blob, t = a.serialized_state(), a.t
    cont_a = drive(a, 400)
    b = Driver(fmu_path, instance_name="other", params={"product": "TOR-oil",
                                                         "track_length": 50.0})
    b.init()
    drive(b, 20)
    b.restore(blob, t)
    assert b.get("lane_count") == 36
    cont_b = drive(b, 400)
    a.close()
    b.close()
    assert cont_a[:, 0].min() < 0.57  # the wheels met the product
    np.testing.assert_array_equal(cont_a, cont_b)


def test_an_application_before_a_patch_off_the_lanes_stays_on_the_outer_lane():
    # y = -50 mm with b = 5 mm misses all 36 lanes (-36 .. 36 mm): the wheel does not
    # interact (mu_clean), and the application goes into lane 0, the outer lane on its
    # side (sim.lateral.application_shares, the field simulator's rule; docs/fmu.md, "Lanes")
    m = RailCoSimulation(RailParameters(product="FM-A", dose=2e-4, lane_count=36), 1)
    u = np.zeros((len(INPUTS), 1))
    u[0], u[1], u[2], u[5], u[Y] = 80e3, 10.0, 0.02, -1.0, -0.05
    m.place(u)
    u[5] = 0.5
    assert m.step(u) == []
    assert m._lanes.rail[0, 0] == 2e-4 and np.count_nonzero(m._lanes.rail) == 1
    assert m.out[2][0] == 0.58 and m.out[5][0] == 0.0
    assert m.applied == m.mass_on_track == 2e-4 and m.lane_ledger()["applied"][0] == 2e-4


def test_a_state_without_lanes_does_not_fit_a_lane_model():
    m, _ = _lane_model()
    plain = RailCoSimulation(RailParameters(product="FM-A"), 4).get_state()
    with pytest.raises(ValueError, match=r"^state does not fit this model: its lanes 0"):
        m.set_state(plain)


# --- 5. the ledger with lanes ----------------------------------------------------------------------

@pytest.mark.parametrize("edge", [0.0, 0.3])
def test_mass_ledger_with_lanes(edge):
    # mass_on_track: the exact running sum of every lane mass on the track (== fsum, O(1)
    # to read); the ledger closes to round-off of the running totals (1e-12); per lane,
    # without edge transfer, on track - start = applied - consumed - carried off (1e-12 of
    # the applied mass), with edge transfer only the sum over the lanes closes.
    m = RailCoSimulation(RailParameters(product="FM-A", apply_every=1, track_length=60.0,
                                        preceding_axles=4, lane_count=36, edge_share=edge), 4)
    u = np.zeros((len(INPUTS), 4))
    u[0], u[1], u[2] = 80e3, 10.0, 0.03
    u[5] = -1.0 - SPACING
    m.place(u)
    rng = np.random.default_rng(11)
    interactions = 0
    for vehicle in range(6):
        x0 = -1.0 - SPACING
        if vehicle:  # the next vehicle: the same wheels from upstream, through the state
            s = m.get_state()
            assert all(w[0] == m.n_points and w[2] == 0.0 for w in s["wheels"])  # all gone
            assert not np.any(s["lanes"]["wheels"])
            for k, w in enumerate(s["wheels"]):
                w[0], w[1], w[2] = -1, -30.0 - SPACING[k], 0.0
            m.set_state(s)
            x0 = -30.0 - SPACING
        for i in range(1, 160):  # every wheel leaves the 60 m track
            u[5] = x0 + 0.7 * i
            u[Y] = rng.uniform(-0.012, 0.012, 4)
            interactions += len(m._events(u[5].tolist()))
            assert m.step(u) == []
            if i % 23 == 0:
                lanes = [v for w in m.wheels if 0 <= w.point < m.n_points for v in w.lanes]
                assert m.mass_on_track == math.fsum(m._lanes.rail.ravel().tolist() + lanes)
                assert len(m._mass_parts) <= 8
    assert interactions > 400
    total = m.mass_on_track + m.consumed + m.carried_off
    assert total == pytest.approx(m.applied, rel=1e-12)
    t = m.lane_ledger()
    lhs = t["on_rail"] + t["on_wheels"] - t["start"]
    rhs = t["applied"] - t["consumed"] - t["carried_off"]
    assert abs(math.fsum(lhs) - math.fsum(rhs)) <= 1e-12 * m.applied
    if edge == 0.0:
        assert np.max(np.abs(lhs - rhs)) <= 1e-12 * m.applied
    else:
        assert np.max(np.abs(lhs - rhs)) > 1e-9 * m.applied  # product moved between lanes
    assert np.count_nonzero(t["applied"]) > 10  # the band wandered over many lanes


# --- 6. parameters, model description ---------------------------------------------------------------

def test_lane_parameters_are_checked():
    with pytest.raises(ValueError, match=r"^lane_count x lane_width = 40 x 0.002 m = 0.08 m is "
                       r"wider than head_width = 0.072 m"):
        RailCoSimulation(RailParameters(lane_count=40), 1)
    with pytest.raises(ValueError, match=r"^lane_count = 1001 is outside the accepted range: "
                       r"whole number >= 0 and <= 1000$"):
        RailCoSimulation(RailParameters(lane_count=1001), 1)
    with pytest.raises(ValueError, match=r"^edge_share = 1.5 is outside the accepted range"):
        RailCoSimulation(RailParameters(edge_share=1.5), 1)
    # edge_share acts only with lanes: refused, not ignored, without them (review M3)
    with pytest.raises(ValueError, match=r"^edge_share = 0.3 acts only with lanes: "
                       r"lane_count >= 1 \(accepted with lane_count = 0: 0\)$"):
        RailCoSimulation(RailParameters(edge_share=0.3), 4)
    RailCoSimulation(RailParameters(edge_share=0.0), 4)
    RailCoSimulation(RailParameters(lane_count=36), 1)  # 36 x 2 mm = 72 mm: fits exactly
    m = RailCoSimulation(RailParameters(lane_count=1), 1)
    assert m._lanes.n == 1 and m._lanes.edges.tolist() == [-1e-3, 1e-3]


def test_model_description_declares_the_lane_interface(fmu_path):
    md = read_model_description(str(fmu_path))
    by = {v.name: v for v in md.modelVariables}
    y = by["wheel[3].y"]
    assert (y.causality, y.unit, y.min, y.max, float(y.start)) == ("input", "m", "-1", "1", 0.0)
    assert "gauge corner" in y.description
    for name, start in (("lane_count", 0), ("head_width", 0.072), ("lane_width", 0.002),
                        ("edge_share", 0.0)):
        v = by[name]
        assert v.causality == "parameter" and float(v.start) == start, name
    assert (by["lane_count"].min, by["lane_count"].max) == ("0", "1000")
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    assert "wheel[2].y" in deps["wheel[1].mu"] and "wheel[4].y" in deps["mass_on_track"]


def test_the_fmu_path_imports_no_numba_with_lanes():
    # the FMU's lanes use the numpy path (the compiled lane engine, sim/_wavefront.py, is numba)
    import subprocess
    from pathlib import Path

    src = Path(__file__).resolve().parents[1] / "fmu_src"
    code = (f"import sys; sys.path.insert(0, {str(src)!r})\n"
            "import numpy as np\n"
            "from torcreep.sim.rail import RailCoSimulation, RailParameters, INPUTS\n"
            "m = RailCoSimulation(RailParameters(lane_count=36, preceding_axles=3, "
            "edge_share=0.1), 2)\n"
            "u = np.zeros((len(INPUTS), 2)); u[0] = 8e4; u[2] = 0.02; u[5] = [-1.0, -3.5]\n"
            "m.place(u)\n"
            "for i in range(40):\n"
            "    u[5] += 0.5; u[8] = [0.003, -0.002]; assert m.step(u) == []\n"
            "print(sorted({n.split('.')[0] for n in sys.modules} & "
            "{'numba', 'scipy', 'matplotlib', 'llvmlite'}))\n")
    r = subprocess.run([sys.executable, "-I", "-c", code], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "[]"


# --- 7. properties ----------------------------------------------------------------------------------

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=25, deadline=None)
@given(edge=st.sampled_from([0.0, 0.05, 1.0]), seed=st.integers(0, 10_000),
       lanes=st.sampled_from([(36, 2e-3), (7, 1e-2), (1, 2e-3)]),
       lifts=st.booleans())
def test_lane_steps_keep_the_exact_ledger(edge, seed, lanes, lifts):
    # Any band path (y anywhere on or off the lanes, jumps of several points per step,
    # lifted wheels): every lane mass stays >= 0, mass_on_track is the exact sum of the
    # lane masses on the track, the ledger closes to 1e-12 and, without edge transfer,
    # so does every lane.
    n, w = lanes
    m = RailCoSimulation(RailParameters(product="TOR-hybrid", apply_every=2, track_length=30.0,
                                        lane_count=n, lane_width=w, edge_share=edge), 2)
    rng = np.random.default_rng(seed)
    u = np.zeros((len(INPUTS), 2))
    u[0], u[1], u[2], u[3] = 80e3, 10.0, 0.02, 0.002
    u[5] = [-1.0, -3.5]
    m.place(u)
    for _ in range(60):
        u[5] += rng.uniform(0.0, 4.0, 2)
        u[Y] = rng.uniform(-0.05, 0.05, 2)
        if lifts:
            u[0] = np.where(rng.random(2) < 0.2, 0.0, 80e3)
        assert m.step(u) == []
        on = [v for wh in m.wheels if 0 <= wh.point < m.n_points for v in wh.lanes]
        assert m.mass_on_track == math.fsum(m._lanes.rail.ravel().tolist() + on)
        assert m._lanes.rail.min() >= 0.0 and min(on, default=0.0) >= 0.0
    assert m.applied > 0
    total = m.mass_on_track + m.consumed + m.carried_off
    assert total == pytest.approx(m.applied, rel=1e-12)
    t = m.lane_ledger()
    if edge == 0.0:
        lhs = t["on_rail"] + t["on_wheels"] - t["start"]
        assert np.max(np.abs(lhs - (t["applied"] - t["consumed"] - t["carried_off"]))) \
            <= 1e-12 * m.applied


# --- 8. a diagnosis's model.toml with [lanes] (model_file; torcreep field --model) ----------------

def _model_toml(tmp_path, lanes: str, simulation: str = "") -> str:
    f = tmp_path / "model.toml"
    f.write_text('product = "FM-A"\n[simulation]\n' + simulation + "[lanes]\n" + lanes)
    return str(f)


def test_model_file_lanes_set_the_fmu_lanes(tmp_path):
    # [lanes] as torcreep diagnose writes it (edge_share and the survey's widths): the lanes
    # are the field simulator's, round(72 mm / 2 mm) = 36 (whatever lane_count says), and
    # the model steps bit-identically to one given the same lane parameters directly
    f = _model_toml(tmp_path, "head_width = 0.072\nlane_width = 0.002\nedge_share = 0.15\n")
    via_file = RailParameters(product="FM-A", apply_every=1, model_file=f)
    direct = RailParameters(product="FM-A", apply_every=1, lane_count=36, edge_share=0.15)
    assert via_file.lane_parameters() == replace(via_file, lane_count=36, edge_share=0.15)
    models = [RailCoSimulation(p, 4) for p in (via_file, direct)]
    assert models[0].p == via_file  # the parameters themselves are not changed
    u = np.zeros((len(INPUTS), 4))
    u[0], u[1], u[2] = 80e3, 10.0, 0.03
    for i in range(40):
        u[5] = -1.0 - SPACING + 0.9 * i
        u[Y] = 0.006 * np.sin(0.3 * i + np.arange(4))
        assert [m.step(u) for m in models] == [[], []]
        assert models[0].out == models[1].out
    a, b = (json.dumps(m.get_state()) for m in models)
    assert a == b and models[0]._lanes.n == 36 and models[0]._lanes.edge_share == 0.15
    assert models[0].mass_on_track > 0
    # lane_count in the table: those lanes (3 mm wide, edges -30 .. 30 mm)
    f = _model_toml(tmp_path, "lane_count = 20\nlane_width = 0.003\n")
    m = RailCoSimulation(RailParameters(model_file=f, lane_count=36), 1)
    assert m._lanes.n == 20 and m._lanes.edges[[0, -1]].tolist() == pytest.approx([-0.03, 0.03])
    assert m._lanes.edge_share == 0.0
    # a model.toml without [lanes]: the lane parameters act (here: none)
    plain = tmp_path / "plain.toml"
    plain.write_text("[simulation]\nwander = 0.5\n")
    assert RailCoSimulation(RailParameters(model_file=str(plain)), 1)._lanes is None


def test_model_file_lanes_are_checked(tmp_path):
    f = _model_toml(tmp_path, "edge_shar = 0.1\n")
    with pytest.raises(ValueError, match=re.escape(f"{f}: unknown key 'lanes.edge_shar'; "
                                                   "known: lane_count, head_width, lane_width, "
                                                   "edge_share")):
        RailCoSimulation(RailParameters(model_file=f), 1)
    f = _model_toml(tmp_path, "edge_share = 1.5\n")
    with pytest.raises(ValueError, match=re.escape(f"model_file {f} [lanes]: edge_share = 1.5 "
                                                   "is outside the accepted range")):
        RailCoSimulation(RailParameters(model_file=f), 1)
    f = _model_toml(tmp_path, "lane_count = 40\n")
    with pytest.raises(ValueError, match=re.escape(f"{f} [lanes]: lane_count x lane_width = 40 "
                                                   "x 0.002 m = 0.08 m is wider than head_width "
                                                   "= 0.072 m")):
        RailCoSimulation(RailParameters(model_file=f), 1)
    # the FMU's own widths are what the table's missing ones default to: 40 x 2 mm fit on
    # a 100 mm head
    m = RailCoSimulation(RailParameters(model_file=f, head_width=0.1), 1)
    assert m._lanes.n == 40
    f = _model_toml(tmp_path, "lane_count = 2.5\n")
    with pytest.raises(ValueError, match=r"lane_count = 2.5 is outside the accepted range: "
                       r"whole number >= 1$"):
        RailCoSimulation(RailParameters(model_file=f), 1)


def test_fmu_model_file_lanes_give_the_field_simulators_lane_run(fmu_path, tmp_path):
    # Through fmpy: lanes and edge transfer only from model_file (lane_count, edge_share
    # left at their defaults 0), driven through the curve, equal the reference lane run
    # with Lanes(edge_share=0.15) to 1e-9 as the lane-parameter test above (measured 0)
    f = _model_toml(tmp_path, "head_width = 0.072\nlane_width = 0.002\nedge_share = 0.15\n")
    params = {"product": "FM-A", "dose": 2e-4, "apply_every": 1, "track_length": 100.0,
              "model_file": f}
    sc = FieldScenario(FMA, Applicator(2e-4, every=1), Traffic(4, Q=80e3, v=10.0, cx=0.05),
                       100.0)
    band = _band(CURVE, sc, 4)
    prof, state, _ = _drive_lanes(fmu_path, params, band)
    ref = _quiet(simulate_lanes_reference, sc, Lanes(edge_share=0.15, layout=CURVE), keep="all")
    for k in range(4):
        np.testing.assert_allclose(prof[k]["out"][:, 0], ref.mu[k], rtol=1e-9, atol=0)
        assert np.max(np.abs(prof[k]["rail"] - ref.m_rail[k])) <= 1e-9 * 2e-4
        assert np.max(np.abs(prof[k]["wheel"] - ref.m_wheel[k])) <= 1e-9 * 2e-4
    assert np.max(np.abs(np.array(state["lanes"]["rail"]) - ref.rail_final)) <= 1e-9 * 2e-4


def test_torcreep_field_model_applies_the_lanes(tmp_path, capsys):
    # torcreep field --model: the [lanes] table runs the lane model with its edge share
    # (over a layout's [lanes]); lane_count n becomes n lanes of lane_width
    from torcreep.cli import main

    f = _model_toml(tmp_path, "edge_share = 0.15\n", simulation="wander = 0.5\n")
    base = ["field", "--passes", "4", "--length", "60", "--creepage", "0.05"]
    assert _quiet(main, base + ["--model", f, "--out", str(tmp_path / "a")]) == 0
    out = capsys.readouterr().out
    assert " x 36 lanes " in out and "edge share 0.15" in out
    f = _model_toml(tmp_path, "lane_count = 20\nlane_width = 0.003\nedge_share = 0.1\n")
    layout = tmp_path / "layout.toml"
    layout.write_text("[track]\nwander = 0.002\n[lanes]\nedge_share = 0.3\nlane_width = 0.001\n")
    assert _quiet(main, base + ["--layout", str(layout), "--model", f,
                                "--out", str(tmp_path / "b")]) == 0
    out = capsys.readouterr().out
    assert " x 20 lanes " in out and "edge share 0.1\n" in out


@pytest.mark.parametrize("lanes", ["lane_count = 50\nlane_width = 0.002\nhead_width = 0.072\n",
                                   "lane_count = 40\n"], ids=["50x2mm-on-72mm", "40-defaults"])
def test_field_and_fmu_refuse_the_same_model_file_lanes(tmp_path, capsys, lanes):
    # review M4: 50 lanes of 2 mm (100 mm) do not fit on a 72 mm head; the FMU refused the
    # file, torcreep field --model ran 50 lanes on a 100 mm head. Now both refuse it with
    # the message naming lane_count, lane_width and head_width (one rule,
    # physics.lanes.check_lanes_fit, applied by sim.extensions.read_model_lanes).
    from torcreep.cli import main

    f = _model_toml(tmp_path, lanes)
    n = 50 if "50" in lanes else 40
    msg = f"{f} [lanes]: lane_count x lane_width = {n} x 0.002 m = {n * 0.002:g} m is wider " \
          "than head_width = 0.072 m"
    with pytest.raises(ValueError, match=re.escape(msg)):
        RailCoSimulation(RailParameters(model_file=f), 1)
    assert _quiet(main, ["field", "--passes", "2", "--length", "20", "--model", f,
                         "--out", str(tmp_path / "out")]) == 1
    assert msg in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
