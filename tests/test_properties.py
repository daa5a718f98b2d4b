"""Property tests (hypothesis): conservation and bounds of the TOR product model."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import torcreep
from torcreep.physics.tor import consumption_rate, distribution_ratio, wheel_rail_interaction

PRODUCTS = list(torcreep.load_catalogue().values())
# 0 to 2 g. Subnormal masses (< 2.2e-308 kg) are excluded: the physics floors
# divisors at the smallest normal double to stay branch-free (docs/model.md, 5).
mass = st.floats(0.0, 2e-3, allow_nan=False, allow_subnormal=False)
product = st.sampled_from(PRODUCTS)
factor = st.floats(0.0, 20.0)
cycles = st.integers(1, 10_000)


@given(product, mass, mass, factor, factor)
@settings(max_examples=400, deadline=None)
def test_consumption_is_within_zero_and_the_mass_present(p, m, m0, fp, fc):
    dm = consumption_rate(m, m0, p, fp, fc)
    assert 0.0 <= dm <= m
    if m == 0.0:
        assert dm == 0.0


@given(product, mass, st.floats(0.2, 1.0))
def test_friction_stays_between_mu_TOR_and_mu_clean(p, m, mu_clean):
    mu = torcreep.tor_friction_coefficient(torcreep.capped_mass(m, p.kx), mu_clean, p.mu_TOR, p.km)
    assert p.mu_TOR <= mu <= mu_clean


@given(product, mass, cycles)
def test_distribution_ratio_within_half_and_one(p, m, N):
    k = distribution_ratio(m, N, p)
    assert 0.5 <= k <= 1.0


@given(product, mass, mass, cycles, mass, factor, factor)
@settings(max_examples=500, deadline=None)
def test_one_interaction_conserves_mass(p, mr, mw, N, m0, fp, fc):
    r, w, dm, mu = wheel_rail_interaction(mr, mw, N, m0, p, 0.58, fp, fc)
    assert r >= 0.0 and w >= 0.0 and dm >= 0.0
    # in = out + consumed, to round-off of the inputs (Eq. 9, R15)
    assert abs((mr + mw) - (r + w + dm)) <= 4 * np.spacing(max(mr + mw, 1e-300))
    assert p.mu_TOR <= mu <= 0.58
    # only the difference moves, never past equality (R11.4)
    if mr >= mw:
        assert r >= w - 4 * np.spacing(max(r, 1e-300))
    else:
        assert w >= r - 4 * np.spacing(max(w, 1e-300))
