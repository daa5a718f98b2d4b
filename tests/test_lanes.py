"""Lanes across the rail head: Hertz load shares, reduction to the report's model, ledger."""

import functools
import importlib.util
import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import torcreep
from torcreep.physics.lanes import (
    hertz_lane_shares,
    hertz_lateral_line_load,
    lane_edges,
    lane_interaction,
)
from torcreep.physics.tor import wheel_rail_interaction
from torcreep.sim.field import Applicator, FieldScenario, Traffic, simulate_field
from torcreep.sim.lateral import (
    Lanes,
    Segment,
    TrackLayout,
    simulate_lanes,
    simulate_lanes_reference,
)

FMA = torcreep.get_product("FM-A")


def scenario(P=12, length=60.0, dose=2e-4, every=1, **traffic):
    return FieldScenario(FMA, Applicator(dose, every), Traffic(P, **traffic), length)


def quiet(fn, *a, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", torcreep.CalibrationRangeWarning)
        return fn(*a, **kw)


# --- the Hertz lateral load distribution ----------------------------------------------

def _lane_engines():
    """The three lane engines by name (the compiled one when numba is installed)."""
    sims = {"reference": simulate_lanes_reference,
            "numpy": functools.partial(simulate_lanes, engine="numpy")}
    if importlib.util.find_spec("numba"):
        sims["compiled"] = functools.partial(simulate_lanes, engine="compiled")
    return sims


def test_line_load_integrates_to_one():
    # q(y)/Q = 3/(4b)(1 - (y/b)^2): its integral over [-b, b] is 3/(4b) * 4b/3 = 1;
    # trapezoid on 20001 points, error ~ b^3 q''/12 / n^2 ~ 1e-9
    b = 5e-3
    y = np.linspace(-b, b, 20001)
    assert np.trapezoid(hertz_lateral_line_load(y, b), y) == pytest.approx(1.0, abs=1e-8)


def test_lane_shares_hand_values():
    # b = 5 mm centred at 0, lanes 2 mm wide: lane [0, 2 mm] spans u = 0 .. 0.4,
    # share = (3/4)(0.4 - 0.4^3/3) = 0.75 * 0.378666... = 0.284; lane [4, 6 mm] spans
    # u = 0.8 .. 1 (clipped): (3/4)((1 - 1/3) - (0.8 - 0.512/3)) = 0.75 * 0.037333 = 0.028
    e = lane_edges(72e-3, 2e-3)
    s = hertz_lane_shares(0.0, 5e-3, e)
    mid = e.size // 2  # lane index whose left edge is y = 0
    assert s[mid] == pytest.approx(0.284, rel=1e-12)
    assert s[mid + 2] == pytest.approx(0.028, rel=1e-12)
    assert s[mid - 1] == pytest.approx(0.284, rel=1e-12)  # symmetry
    assert s.sum() == pytest.approx(1.0, abs=1e-15)
    assert np.count_nonzero(s) == 6  # [-6, 6] mm: lanes -3 .. 2


def test_patch_off_the_lanes_is_rejected():
    e = lane_edges(72e-3, 2e-3)
    with pytest.raises(ValueError, match=r"^y = 0.1 m puts the patch \(half-width b = 0.005 m\) "
                       r"off the lanes \[-0.036, 0.036\] m$"):
        hertz_lane_shares(0.1, 5e-3, e)


# --- one interaction -------------------------------------------------------------------

@settings(max_examples=200, deadline=None)
@given(M=st.floats(0.0, 1e-3), W=st.floats(0.0, 1e-3), y=st.floats(-0.02, 0.02),
       N=st.integers(1, 200), m0=st.floats(0.0, 5e-4))
def test_proportional_lanes_reduce_to_one_lane(M, W, y, N, m0):
    # lane masses in proportion to the load shares: every lane is s_l times the one-lane
    # result, so the sums equal wheel_rail_interaction to round-off
    s = hertz_lane_shares(y, 5e-3, lane_edges())
    r, w, dm, mu, _ = lane_interaction(M * s, W * s, s, float(N), m0, FMA, 0.58, 1.0, 1.0)
    r1, w1, dm1, mu1 = wheel_rail_interaction(M, W, float(N), m0, FMA, 0.58, 1.0, 1.0)
    scale = max(M + W, 1e-30)
    assert abs(r.sum() - r1) <= 1e-12 * scale
    assert abs(w.sum() - w1) <= 1e-12 * scale
    assert abs(dm.sum() - dm1) <= 1e-12 * scale
    assert mu == pytest.approx(float(mu1), abs=1e-12)


@settings(max_examples=200, deadline=None)
@given(r=st.lists(st.floats(0.0, 1e-4), min_size=36, max_size=36),
       w=st.lists(st.floats(0.0, 1e-4), min_size=36, max_size=36),
       y=st.floats(-0.03, 0.03), e=st.floats(0.0, 1.0), N=st.integers(1, 50))
def test_lane_interaction_conserves_mass(r, w, y, e, N):
    r, w = np.array(r), np.array(w)
    s = hertz_lane_shares(y, 5e-3, lane_edges())
    ro, wo, dm, mu, mul = lane_interaction(r, w, s, float(N), 2e-4, FMA, 0.58, 1.0, 1.0, e)
    total = r.sum() + w.sum()
    assert abs(ro.sum() + wo.sum() + dm.sum() - total) <= 1e-12 * max(total, 1e-30)
    assert np.all(ro >= 0) and np.all(wo >= 0) and np.all(dm >= 0)
    assert FMA.mu_TOR - 1e-15 <= mu <= 0.58 + 1e-15
    # uncovered lanes do not interact (edge product is only added to the wheel)
    out = s == 0
    assert np.array_equal(ro[out], r[out])
    assert np.all(wo[out] >= w[out])



@settings(max_examples=300, deadline=None)
@given(r=st.lists(st.floats(0.0, 1e-4), min_size=36, max_size=36),
       w=st.lists(st.floats(0.0, 1e-4), min_size=36, max_size=36),
       y=st.floats(-0.05, 0.05), b=st.floats(1e-4, 2e-2), e=st.floats(0.0, 1.0),
       N=st.integers(1, 50), width=st.sampled_from([2e-3, 1e-3, 3.7e-3]))
def test_scalar_lane_twins_equal_the_numpy_lane_step(r, w, y, b, e, N, width):
    # The FMU's lane step (torcreep.physics._scalar.lane_shares / lane_interaction: the
    # twins of lanes.lane_shares_window / lane_interaction_window on Python floats)
    # against the field simulator's numpy functions (sim.lateral._shares,
    # lanes.lane_interaction), a second implementation of the same equations. Expected
    # to ~1e-15 relative: numpy sums the shares pairwise and its exp differs from
    # glibc's by an ulp on some arguments; 1e-13 leaves room for 36 lanes of round-off.
    from torcreep.physics import _scalar
    from torcreep.sim.lateral import _shares

    edges = lane_edges(36 * width, width)
    lo, win = _scalar.lane_shares(y, b, edges.tolist())
    s_ref = _shares(y, b, edges)
    s = np.zeros(36)
    s[lo:lo + len(win)] = win
    np.testing.assert_allclose(s, s_ref, rtol=1e-13, atol=1e-16)
    assert np.array_equal(s > 0.0, s_ref > 0.0)  # the same lanes covered
    ro, wo, cov, dm, mu = _scalar.lane_interaction(r, w, lo, win, float(N), 2e-4, FMA, 0.58,
                                                   1.0, 0.8, e)
    ro_ref, wo_ref, dm_ref, mu_ref, _ = lane_interaction(np.array(r), np.array(w), s_ref,
                                                         float(N), 2e-4, FMA, 0.58, 1.0, 0.8, e)
    scale = max(sum(r) + sum(w), 1e-30)
    assert np.max(np.abs(np.array(ro) - ro_ref)) <= 1e-13 * scale
    assert np.max(np.abs(np.array(wo) - wo_ref)) <= 1e-13 * scale
    d = np.zeros(36)
    d[cov] = dm
    assert np.max(np.abs(d - dm_ref)) <= 1e-13 * scale
    assert cov == np.flatnonzero(s_ref).tolist()
    assert mu == pytest.approx(mu_ref, rel=1e-13)
    assert all(type(v) is float for v in ro + wo + dm + [mu])  # Python floats: no numpy


# --- the field simulator with lanes ----------------------------------------------------

def test_fixed_position_reduces_to_report_model():
    # every product lane covered at a fixed position (y = 0, no wander): the application
    # goes in by the load shares, lane masses stay proportional to them, the contact
    # friction and the summed masses equal simulate_field to round-off (bound 1e-12)
    sc = scenario(P=20, length=100.0)
    ref = quiet(simulate_field, sc, keep="all", engine="diagonal")
    for sim in _lane_engines().values():
        res = quiet(sim, sc, Lanes(), keep="all")
        assert np.max(np.abs(res.mu - ref.mu)) <= 1e-12
        assert np.max(np.abs(res.m_rail.sum(-1) - ref.m_rail)) <= 1e-12 * 2e-4
        assert np.max(np.abs(res.m_wheel.sum(-1) - ref.m_wheel)) <= 1e-12 * 2e-4


CURVE = TrackLayout(segments=(Segment("tangent", 20.0), Segment("transition", 15.0),
                              Segment("curve", 100.0, radius=300.0, direction="right",
                                      sway=4e-3, sway_wavelength=20.0)),
                    wander=3e-3, seed=4)


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
@pytest.mark.parametrize("edge", [0.0, 0.15])
def test_engines_equal_reference_loop(edge, engine):
    # the anti-diagonal engine evaluates the same interactions in another order, the
    # compiled loop in the same order with sequential sums: equal to round-off
    # (1e-12 of the dose; measured ~2e-17)
    if engine == "compiled":
        pytest.importorskip("numba")
    sc = scenario(P=10, length=70.0, every=3)
    ln = Lanes(edge_share=edge, layout=CURVE)
    a = quiet(simulate_lanes, sc, ln, keep=[1, 5, 10], engine=engine)
    b = quiet(simulate_lanes_reference, sc, ln, keep=[1, 5, 10])
    assert np.max(np.abs(a.mu - b.mu)) <= 1e-12
    assert np.max(np.abs(a.m_rail - b.m_rail)) <= 1e-12 * 2e-4
    assert np.max(np.abs(a.m_wheel - b.m_wheel)) <= 1e-12 * 2e-4
    assert np.allclose(a.summary["consumed_kg"], b.summary["consumed_kg"], rtol=1e-10, atol=0)
    assert np.allclose(a.summary["mu_mean"], b.summary["mu_mean"], rtol=0, atol=1e-12)
    assert np.array_equal(a.band_y, b.band_y) or np.max(np.abs(a.band_y - b.band_y)) < 1e-15
    assert a.lane_interactions == b.lane_interactions
    assert abs(a.ledger["carried_off_kg"] - b.ledger["carried_off_kg"]) <= 1e-12 * 2e-4


@settings(max_examples=15, deadline=None)
@given(edge=st.floats(0.0, 1.0), wander=st.floats(0.0, 8e-3), seed=st.integers(0, 99),
       y_high=st.floats(-0.02, 0.02), every=st.integers(1, 4))
def test_ledger_closes_with_lanes(edge, wander, seed, y_high, every):
    # applied = on rail + consumed + carried off, exact to round-off (R15)
    layout = TrackLayout(segments=(Segment("tangent", 10.0), Segment("transition", 10.0),
                                   Segment("curve", 30.0, y_high=y_high)),
                         rail="right", wander=wander, seed=seed)
    for engine in ("numpy", "compiled"):
        res = quiet(simulate_lanes, scenario(P=8, length=40.0, every=every),
                    Lanes(edge_share=edge, layout=layout), engine=engine)
        assert res.ledger["closure_rel"] <= 1e-13
    assert math.isclose(res.ledger["applied_kg"], math.fsum(
        [res.ledger["on_rail_kg"], res.ledger["consumed_kg"], res.ledger["carried_off_kg"]]),
        rel_tol=1e-13)


def test_band_position_of_a_layout():
    # tangent 0, transition linear to the curve's value, the high rail of a right-hand
    # curve is the left rail
    lay = TrackLayout(segments=(Segment("tangent", 10.0), Segment("transition", 10.0),
                                Segment("curve", 10.0, direction="right", y_high=0.01,
                                        y_low=-0.005)), rail="left")
    y = lay.band_position([0.0, 9.9, 15.0, 25.0, 40.0])
    assert np.allclose(y, [0.0, 0.0, 0.005, 0.01, 0.01], atol=1e-15)
    low = TrackLayout(segments=lay.segments, rail="right")
    assert low.band_position([25.0])[0] == pytest.approx(-0.005)


def test_bad_segment_is_rejected():
    with pytest.raises(ValueError, match=r"^segments\[0\]: unknown key\(s\) radious; accepted: "
                       r"direction, kind, length, radius, sway, sway_wavelength, y, y_high, "
                       r"y_low$"):
        TrackLayout.from_dict({"segments": [{"kind": "curve", "length": 10.0, "radious": 1.0}]})
    with pytest.raises(ValueError, match=r"^kind = 'bend' is not one of 'tangent', 'transition', "
                       r"'curve'"):
        TrackLayout.from_dict({"segments": [{"kind": "bend", "length": 10.0}]})


# --- an application before a patch off every lane (docs/model.md 8, the FMU rail's rule) ---

@pytest.mark.parametrize("y, lane", [(-0.05, 0), (0.05, 35)])
def test_band_off_the_lanes_puts_the_application_on_the_outer_lane(y, lane):
    # The band at y = -50 mm (+50 mm) with b = 5 mm covers none of the 36 lanes
    # (-36 .. 36 mm) anywhere: no wheel interacts (mu_clean, nothing consumed), and every
    # application lies in the outer lane on that side at x_0 (the rule the FMU's rail
    # follows). Dose 2^-12 kg: 8 of them sum exactly, so the ledger closes exactly
    # (closure 0, not only to round-off), in every engine.
    dose = 2.0**-12
    sc = scenario(P=8, length=40.0, dose=dose)
    ln = Lanes(layout=TrackLayout(segments=(Segment("tangent", 1e9, y=y),)))
    for name, sim in _lane_engines().items():
        res = quiet(sim, sc, ln, keep="all")
        expected = np.zeros_like(res.rail_final)
        expected[0, lane] = 8 * dose
        assert np.array_equal(res.rail_final, expected), name
        assert res.ledger["closure_rel"] == 0.0, name
        assert res.ledger["applied_kg"] == res.ledger["on_rail_kg"] == 8 * dose, name
        assert res.ledger["consumed_kg"] == res.ledger["carried_off_kg"] == 0.0, name
        assert np.all(res.mu == sc.polach.mu0), name
        # (mu_mean: a sum of n_points terms mu / n_points, equal to mu0 to round-off)
        assert np.allclose(res.summary["mu_mean"], sc.polach.mu0, rtol=0, atol=1e-15), name
        assert not np.any(res.m_wheel) and res.lane_interactions == 0, name


# the band leaves the lanes at the applicator for passes 1 and 3 of 4 (uniform wander
# around 30 mm: 42.3 and 43.2 mm, b = 5.0 mm beyond the 36 mm edge), covers lanes for
# passes 2 and 4, and comes onto the head through the transition into the curve
OFF = TrackLayout(segments=(Segment("tangent", 10.0, y=0.03), Segment("transition", 15.0),
                            Segment("curve", 100.0, radius=300.0, direction="right",
                                    y_high=-0.01, sway=6e-3, sway_wavelength=20.0)),
                  wander=8e-3, wander_kind="uniform", seed=4)


def _off_at_applicator(layout, sc, passes):
    # passes whose patch at x_0 covers no lane: |y| - b >= 36 mm (layout's public methods)
    y = (layout.band_position(sc.x[:1])[0] + layout.offsets(passes)
         + layout.sway_amplitude(sc.x[:1])[0]
         * np.sin(layout.sway_angle(sc.x[:1])[0] + layout.phases(passes)))
    b = sc.geometry.semi_axes(sc.traffic.Q)[1]
    return np.abs(y) - b >= 0.036


@pytest.mark.parametrize("edge", [0.0, 0.15])
def test_band_leaving_the_lanes_at_the_applicator_keeps_the_ledger_and_engines_equal(edge):
    # A band that leaves the lanes at some applications and not at others: the ledger
    # closes to round-off (1e-13 as test_ledger_closes_with_lanes; measured 1.4e-16;
    # before the rule every engine dropped 2 of the 4 applications, closure 0.5), the
    # outer lane at x_0 holds product, and the numpy and compiled engines equal the
    # reference loop as in test_engines_equal_reference_loop (1e-12; measured: mu 2.2e-16,
    # masses 7e-17 of the dose; before, the numpy engine gave mu = 0 for a patch off
    # every lane instead of mu_clean).
    sc = scenario(P=4, length=100.0, dose=2e-4, cx=0.05)
    off = _off_at_applicator(OFF, sc, 4)
    assert off.tolist() == [True, False, True, False]
    ln = Lanes(edge_share=edge, layout=OFF)
    res = {name: quiet(sim, sc, ln, keep="all") for name, sim in _lane_engines().items()}
    ref = res["reference"]
    assert ref.m_rail[0, 0, 35] == 2e-4  # pass 1's application, untouched by pass 1
    assert ref.mu.min() < 0.5  # the wheels met product on the lanes
    for name, r in res.items():
        assert r.ledger["closure_rel"] <= 1e-13, name
        assert r.ledger["applied_kg"] == pytest.approx(8e-4, rel=1e-15), name
        assert np.max(np.abs(r.mu - ref.mu)) <= 1e-12, name
        assert np.max(np.abs(r.m_rail - ref.m_rail)) <= 1e-12 * 2e-4, name
        assert np.max(np.abs(r.m_wheel - ref.m_wheel)) <= 1e-12 * 2e-4, name
        assert np.max(np.abs(r.rail_final - ref.rail_final)) <= 1e-12 * 2e-4, name
        assert np.allclose(r.summary["mu_mean"], ref.summary["mu_mean"], rtol=0, atol=1e-12)
        assert r.lane_interactions == ref.lane_interactions, name


# --- clean_friction_drift with lanes (review H1) ----------------------------------------

def test_drift_with_lanes_at_a_fixed_position_equals_the_one_lane_drift():
    # clean_friction_drift (mu_clean -> mu_clean + 0.1 over 10 passes) with every product
    # lane covered at a fixed position (y = 0): the lane engines apply the drift as the
    # one-lane simulator does (Eq. 8 affine in mu_clean), so friction, summaries and the
    # damage columns equal simulate_field's with the same drift to round-off (1e-12;
    # before the fix the lane engines returned the undrifted friction, ~0.05 apart)
    from dataclasses import replace

    from torcreep.sim.damage import damage_summary

    sc = replace(scenario(P=30, length=100.0), mu_clean_drift=(0.1, 10.0))
    ref = quiet(simulate_field, sc, keep="all", engine="diagonal")
    plain = quiet(simulate_field, replace(sc, mu_clean_drift=None), keep="all",
                  engine="diagonal")
    assert np.max(np.abs(ref.mu - plain.mu)) > 0.01  # the drift really acts
    dref = quiet(damage_summary, sc, ref)
    for sim in _lane_engines().values():
        res = quiet(sim, sc, Lanes(), keep="all")
        assert np.max(np.abs(res.mu - ref.mu)) <= 1e-12
        for key in ("mu_mean", "mu_end"):
            assert np.max(np.abs(res.summary[key] - ref.summary[key])) <= 1e-12
        assert np.max(np.abs(res.m_rail.sum(-1) - ref.m_rail)) <= 1e-12 * 2e-4
        d = quiet(damage_summary, sc, res)
        for key in ("tgamma_mean", "tgamma_max"):  # [N], values ~1e3: 1e-12 relative
            np.testing.assert_allclose(d[key], dref[key], rtol=1e-12, atol=0)
        for key in ("fi_surf_mean", "fi_surf_max"):
            np.testing.assert_allclose(d[key], dref[key], rtol=0, atol=1e-12)


# --- one parser for [lanes] tables (review L2) -------------------------------------------

@pytest.mark.parametrize("table, message", [
    ({"edge_shar": 0.1}, "{w}: unknown key 'lanes.edge_shar'; known: {keys}"),
    ({"edge_share": "x"}, "{w}: lanes.edge_share = 'x' is not a number"),
    ({"edge_share": True}, "{w}: lanes.edge_share = True is not a number"),
])
def test_every_lanes_table_reader_gives_the_same_messages(tmp_path, table, message):
    # a scenario's [lanes], a survey's meta and a model.toml's [lanes] are parsed by one
    # function (sim.lateral.lane_table): the same messages, naming the source and the key
    # (before: three parsers, keys listed in different orders and formats)
    import re

    import tomli_w

    from torcreep.diagnosis.field import survey_lanes
    from torcreep.sim.extensions import read_model_lanes
    from torcreep.studies.scenario import study_from_dict

    keys = "head_width, lane_width, edge_share"
    with pytest.raises(ValueError, match="^" + re.escape(message.format(w="scenario", keys=keys))
                       + "$"):
        study_from_dict({"lanes": table})
    with pytest.raises(ValueError, match="^" + re.escape(message.format(w="meta.toml", keys=keys))
                       + "$"):
        survey_lanes({"lanes": table}, where="meta.toml")
    f = tmp_path / "model.toml"
    f.write_text('product = "FM-A"\n' + tomli_w.dumps({"lanes": table}))
    with pytest.raises(ValueError, match="^" + re.escape(message.format(
            w=str(f), keys="lane_count, " + keys)) + "$"):
        read_model_lanes(f)


def test_lanes_from_table_names_the_source_for_ranges_and_layouts():
    ln = Lanes.from_table({"edge_share": 0.2, "lane_width": 0.004}, "a.toml",
                          {"rail": "right", "wander": 0.002})
    assert ln == Lanes(lane_width=0.004, edge_share=0.2,
                       layout=TrackLayout(rail="right", wander=0.002))
    assert Lanes.from_table(None, "a.toml") == Lanes()
    with pytest.raises(ValueError, match=r"^a\.toml: lanes: edge_share = 1\.5 is outside"):
        Lanes.from_table({"edge_share": 1.5}, "a.toml")
    with pytest.raises(ValueError, match=r"^a\.toml: layout: rail"):
        Lanes.from_table({}, "a.toml", {"rail": "middle"})
