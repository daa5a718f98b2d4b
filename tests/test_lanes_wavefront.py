"""The lane field through the compiled wavefront kernel (issue 22 point 2): equal to the
reference loop, over several blocks of passes, on seeded scenarios.

The kernel (:func:`torcreep.sim._wavefront.lane_wavefront`) advances a block of passes
(16, ``LANE_BLOCK``) at once as a staircase, each pass's covered lanes gathered into the
same vector, so what these tests add to tests/test_lanes.py is runs longer than one
block (the staircase's hand-over of the rail from block to block), another block width, unloaded wheels in the middle of a block,
kept passes in several blocks, bands that leave the lanes at some applications,
the edge transfer, sway and wander, one lateral lane, and the one-lane field through
the same source. Each is compared with :func:`torcreep.sim.lateral.simulate_lanes_reference`
(the plain loop, the specification) or :func:`torcreep.sim.field.simulate_field_reference`.
"""

import warnings

import numpy as np
import pytest

import torcreep
from torcreep.sim.field import (
    Applicator,
    FieldScenario,
    Traffic,
    simulate_field,
    simulate_field_reference,
)
from torcreep.sim.lateral import Lanes, Segment, TrackLayout, simulate_lanes, simulate_lanes_reference

pytest.importorskip("numba")

FMA = torcreep.get_product("FM-A")
DOSE = 2e-4
#: Tolerances: masses to 1e-12 of the dose, friction to 1e-12 (the brief's "<= 1e-12 of
#: the dose"; the kernel's exp is within 1 ulp, its shares multiply by reciprocals and
#: its band centre uses sin(a + b)'s addition theorem: measured ~1e-20 kg and ~3e-16).
MASS_TOL = 1e-12 * DOSE
MU_TOL = 1e-12


def quiet(fn, *a, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", torcreep.CalibrationRangeWarning)
        return fn(*a, **kw)


def _layout(seed: int) -> TrackLayout:
    """A seeded layout: on the head, off it beside the applicator for some passes
    (uniform wander around 30 mm), a transition and a curve with sway."""
    rng = np.random.default_rng(seed)
    return TrackLayout(
        segments=(Segment("tangent", 10.0, y=float(rng.choice([0.0, 0.03]))),
                  Segment("transition", 15.0),
                  Segment("curve", 100.0, radius=300.0, direction="right",
                          y_high=float(rng.uniform(-0.015, 0.015)),
                          sway=float(rng.uniform(0.0, 8e-3)), sway_wavelength=20.0)),
        wander=float(rng.uniform(0.0, 8e-3)), wander_kind=str(rng.choice(["normal", "uniform"])),
        seed=seed)


def _compare(got, ref):
    assert np.max(np.abs(got.mu - ref.mu)) <= MU_TOL
    for k in ("m_rail", "m_wheel", "rail_final"):
        assert np.max(np.abs(getattr(got, k) - getattr(ref, k))) <= MASS_TOL, k
    # band centres: the addition theorem against numpy's sin(a + b) of a rounded sum
    # (angles up to ~40 rad: ~1e-17 m)
    assert np.max(np.abs(got.band_y - ref.band_y)) <= 1e-15
    for k in ("mu_mean", "mu_end"):
        assert np.max(np.abs(got.summary[k] - ref.summary[k])) <= MU_TOL, k
    for k in ("consumed_kg", "carried_off_kg"):
        assert np.max(np.abs(got.summary[k] - ref.summary[k])) <= MASS_TOL, k
    for k in ("consumed_kg", "carried_off_kg", "on_rail_kg"):
        assert abs(got.ledger[k] - ref.ledger[k]) <= MASS_TOL, k
    assert got.ledger["closure_rel"] <= 1e-13
    # the same lanes met: the shares' coverage test decides as the reference's
    assert got.lane_interactions == ref.lane_interactions


@pytest.mark.parametrize("seed, block", [
    (1, None), (2, None),
    # ~8 s each: in CI's slow run, keeping the default suite under 10 min
    pytest.param(3, None, marks=pytest.mark.slow), pytest.param(1, 32, marks=pytest.mark.slow)])
def test_lane_kernel_equals_the_reference_loop_over_several_blocks(seed, block, monkeypatch):
    # 70 passes = 4 full blocks of 16 and one of 6 (2 of 32 and one of 6); every 3rd
    # wheel unloaded from pass 20 on (an unloaded wheel does not interact, inside a
    # block); kept passes in each block; edge transfer drawn per seed
    from torcreep.sim import _wavefront

    if block is not None:
        monkeypatch.setattr(_wavefront, "LANE_BLOCK", block)
    rng = np.random.default_rng(100 + seed)
    Q = np.where((np.arange(70) >= 20) & (np.arange(70) % 3 == 0), 0.0, 80e3)
    sc = FieldScenario(FMA, Applicator(DOSE, every=int(rng.integers(1, 4))), Traffic(70, Q=Q),
                       60.0)
    lanes = Lanes(layout=_layout(seed), edge_share=float(rng.choice([0.0, 0.1, 0.3])))
    keep = [1, 31, 32, 33, 50, 70]
    got = quiet(simulate_lanes, sc, lanes, keep=keep, engine="compiled")
    ref = quiet(simulate_lanes_reference, sc, lanes, keep=keep)
    assert ref.lane_interactions > 0 and ref.ledger["carried_off_kg"] > 0  # not trivial
    _compare(got, ref)


def test_lane_kernel_with_the_band_leaving_the_lanes_and_edge_transfer():
    # the band off the head at the applicator for some passes (the application then
    # lies in the outer lane on its side) and on it for others, edge_share 0.15, 40
    # passes (two blocks)
    layout = TrackLayout(segments=(Segment("tangent", 10.0, y=0.03), Segment("transition", 15.0),
                                   Segment("curve", 100.0, radius=300.0, direction="right",
                                           y_high=-0.01, sway=6e-3, sway_wavelength=20.0)),
                         wander=8e-3, wander_kind="uniform", seed=4)
    sc = FieldScenario(FMA, Applicator(DOSE, 1), Traffic(40, cx=0.05), 100.0)
    lanes = Lanes(layout=layout, edge_share=0.15)
    got = quiet(simulate_lanes, sc, lanes, keep="all", engine="compiled")
    ref = quiet(simulate_lanes_reference, sc, lanes, keep="all")
    # passes whose patch at x_0 covers no lane, |y| - b >= 36 mm (the layout's methods,
    # as tests/test_lanes.py's _off_at_applicator): some, not all
    x0 = sc.x[:1]
    y = (layout.band_position(x0)[0] + layout.offsets(40)
         + layout.sway_amplitude(x0)[0] * np.sin(layout.sway_angle(x0)[0] + layout.phases(40)))
    off = np.abs(y) - sc.geometry.semi_axes(sc.traffic.Q)[1] >= 0.036
    assert 0 < off.sum() < 40
    _compare(got, ref)


def test_one_lateral_lane_is_the_one_lane_field():
    # one lane as wide as the head, the band at its centre: every share is 1, so the
    # lane kernel gives the report's one-lane model (simulate_field_reference) to
    # round-off, and the one-lane kernel (the same source without the shares) too
    sc = FieldScenario(FMA, Applicator(DOSE, 4), Traffic(40), 80.0)
    lanes = Lanes(lane_width=72e-3)
    keep = [1, 33, 40]
    one = quiet(simulate_lanes, sc, lanes, keep=keep, engine="compiled")
    ref = quiet(simulate_field_reference, sc, keep=keep)
    field = quiet(simulate_field, sc, keep=keep, engine="compiled")
    assert one.m_rail.shape[-1] == 1
    for got in (one.mu, field.mu):
        assert np.max(np.abs(got - ref.mu)) <= MU_TOL
    assert np.max(np.abs(one.m_rail[..., 0] - ref.m_rail)) <= MASS_TOL
    assert np.max(np.abs(one.m_wheel[..., 0] - ref.m_wheel)) <= MASS_TOL
    assert np.max(np.abs(field.m_rail - ref.m_rail)) <= MASS_TOL
    assert np.max(np.abs(field.m_wheel - ref.m_wheel)) <= MASS_TOL
