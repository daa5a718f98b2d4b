"""The twin-disc rig's Eq. 10 mass history (R14): the compiled loop against the plain one,
and how it relates to the field model on a one-point track (docs/model.md, "Engines")."""

import dataclasses
import importlib.util

import numpy as np
import pytest

import torcreep
from torcreep.physics.tor import wheel_rail_interaction
from torcreep.sim.twindisc import mass_history

FMA = torcreep.get_product("FM-A")


@pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba not installed")
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_mass_history_equals_the_python_loop(seed):
    # seeded applications (about one cycle in 50, 1e-6 .. 3e-5 kg), pressure and creepage
    # factors varying per cycle, an initial mass: both engines run the one
    # consumption_kernel source (numba's exp against numpy's: last-bit differences,
    # bound 1e-12 relative to the largest value)
    rng = np.random.default_rng(seed)
    n = 3000
    applied = np.where(rng.random(n) < 0.02, rng.uniform(1e-6, 3e-5, n), 0.0)
    f_p, f_c = rng.uniform(0.5, 1.5, n), rng.uniform(0.5, 2.0, n)
    m0 = float(rng.uniform(0.0, 1e-5))
    m_py, c_py = mass_history(FMA, applied, f_p, f_c, m0, engine="python")
    m_nb, c_nb = mass_history(FMA, applied, f_p, f_c, m0, engine="compiled")
    assert c_py.sum() > 0.5 * applied.sum()  # the product is consumed: not a trivial run
    assert np.max(np.abs(m_nb - m_py)) <= 1e-12 * np.max(m_py)
    assert np.max(np.abs(c_nb - c_py)) <= 1e-12 * np.max(c_py)


def _one_point(product, P=60):
    """The field's interaction (R11) on a one-point track, pass after pass: the band
    applied before every 7th pass, every wheel clean at x_0 (R12), N = 1; and Eq. 10 for
    the same applications. (FieldScenario's shortest track has two points, so the
    one-point track is written out with the field's own interaction.)"""
    band = np.where(np.arange(P) % 7 == 0, 2e-5, 0.0)
    f_p, f_c = 1.1, 0.9
    rail, m0 = 0.0, 0.0
    out = np.zeros((P, 3))  # rail after the pass, consumed, carried off on the wheel
    for j in range(P):
        if band[j] > 0.0:
            rail += band[j]
            m0 = band[j]
        rail, wheel, dm, _ = wheel_rail_interaction(rail, 0.0, 1.0, m0, product, 0.58, f_p, f_c)
        out[j] = rail, dm, wheel
    mass, consumed = mass_history(product, band, f_p, f_c, engine="python")
    return out, mass, consumed


def test_eq10_is_the_one_point_field_only_when_the_wheel_takes_nothing():
    # Eq. 10 keeps one mass in the contact and only consumption takes from it. On a
    # one-point track the field's wheel arrives clean (R12) and leaves with the share
    # 1 - k of the mass (Table 8, k_t = 0.5 for FM-A): not the same physics. With
    # k_t = 0 the wheel takes nothing and the two agree (the rail's mass after a pass
    # r (1 - dm/m) against Eq. 10's m - dm: round-off, bound 1e-12 relative).
    field, mass, consumed = _one_point(FMA)
    assert field[:, 2].sum() > 0.1 * 60 / 7 * 2e-5  # the wheels carried product off
    assert abs(field[:, 1].sum() - consumed.sum()) > 0.1 * consumed.sum()
    field, mass, consumed = _one_point(dataclasses.replace(FMA, k_transfer=0.0))
    assert not field[:, 2].any()
    np.testing.assert_allclose(field[:, 1], consumed, rtol=1e-12, atol=0)
    np.testing.assert_allclose(field[:, 0], mass - consumed, rtol=1e-12, atol=1e-30)
