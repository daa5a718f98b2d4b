"""The product catalogue: Tables 7 and 8 as a validated data file (R2, R3)."""

import re

import pytest

import torcreep
from torcreep.products.catalogue import builtin_catalogue_path

# Values as printed in the report's Table 7 (kg or dimensionless) and Table 8
# (mass constant printed in grams, R1). Exact: they are typed, not computed.
TABLE7 = {
    "FM-A": dict(k0=1.0449e-09, km1=1.1617e-06, km2=0.5300, kp=1.8400, kc=0.5700,
                 mu_TOR=0.15, km=1.6290e-04, kx=2.00e-04, kx0=4.82e-04),
    "FM-B": dict(k0=1.2410e-08, km1=3.6770e-06, km2=0.6551, kp=1.0232, kc=0.2778,
                 mu_TOR=0.15, km=1.4198e-04, kx=2.00e-04, kx0=5.89e-04),
    "TOR-oil": dict(k0=2.3016e-09, km1=1.7334e-06, km2=9.1751, kp=-1.4322, kc=0.3365,
                    mu_TOR=0.15, km=2.1523e-05, kx=2.00e-04, kx0=1.0),
    "TOR-grease": dict(k0=9.6262e-13, km1=7.1333e-08, km2=0.1783, kp=2.3383, kc=0.8729,
                       ki1=0.88739, ki2=2.2009e-06, mu_TOR=0.12, km=2.2039e-06,
                       kx=5.38e-05, kx0=1.0),
    "TOR-hybrid": dict(k0=6.3067e-11, km1=9.5581e-07, km2=0.1113, kp=2.3508, kc=0.6434,
                       ki1=0.920, ki2=7.81e-06, mu_TOR=0.05, km=6.0430e-06,
                       kx=4.00e-05, kx0=1.0),
}


def test_builtin_catalogue_is_table_7_and_8():
    cat = torcreep.load_catalogue()
    assert list(cat) == list(TABLE7)
    for name, values in TABLE7.items():
        for key, value in values.items():
            assert getattr(cat[name], key) == value, (name, key)
    # Table 7 "--" for ki1/ki2: f_i = 1, i.e. ki1 = 0 (R2)
    assert cat["FM-A"].ki1 == 0.0 and cat["TOR-oil"].ki1 == 0.0
    # Table 8, mass constants in grams (R1): 0.0582 g and 0.0074 g
    assert cat["FM-A"].k_mass_scale == pytest.approx(0.0582e-3, rel=1e-12)
    assert cat["FM-B"].k_mass_scale == pytest.approx(0.0074e-3, rel=1e-12)
    assert (cat["FM-A"].k_cycle_scale, cat["FM-B"].k_cycle_scale) == (8.3684, 1.2523)
    # R3: the other products borrow FM-A's k and say so
    for name in ("TOR-oil", "TOR-grease", "TOR-hybrid"):
        assert cat[name].k_mass_scale == cat["FM-A"].k_mass_scale
        assert cat[name].k_cycle_scale == cat["FM-A"].k_cycle_scale
        assert cat[name].k_source.startswith("assumed")


def _user_file(tmp_path, body, units=""):
    text = (builtin_catalogue_path().read_text().split('[products."FM-A"]')[0]
            if not units else units) + body
    p = tmp_path / "mine.toml"
    p.write_text(text)
    return p


FM_X = '''
[products."FM-X"]
description = "a user's product"
k0 = 1e-9
km1 = 1e-6
km2 = 0.5
kp = 1.0
kc = 0.5
ki1 = 0.0
ki2 = 0.0
mu_TOR = 0.2
km = 1e-4
kx = 2e-4
kx0 = 5e-4
k_mass_scale = 5e-5
k_cycle_scale = 5.0
'''


def test_user_catalogue_adds_a_product(tmp_path):
    p = _user_file(tmp_path, FM_X)
    cat = torcreep.load_catalogue(p)
    assert "FM-X" in cat and "FM-A" in cat
    assert cat["FM-X"].mu_TOR == 0.2
    assert torcreep.get_product("FM-X", p).km == 1e-4


def test_user_catalogue_in_grams_is_converted(tmp_path):
    units = '[units]\nk0 = "g"\nkm1 = "g"\nki2 = "g"\nkm = "g"\nkx = "g"\nkx0 = "g"\nk_mass_scale = "g"\n'
    p = _user_file(tmp_path, FM_X, units=units)
    prod = torcreep.get_product("FM-X", p)
    assert prod.km == pytest.approx(1e-7, rel=1e-15)
    assert prod.k_mass_scale == pytest.approx(5e-8, rel=1e-15)


def test_missing_key_names_file_product_and_key(tmp_path):
    p = _user_file(tmp_path, FM_X.replace("km = 1e-4\n", ""))
    with pytest.raises(ValueError, match=re.escape(
            f"{p}: product 'FM-X' is missing key 'km' [kg] (decay mass of friction with product (Eq. 8))")):
        torcreep.load_catalogue(p)


def test_out_of_range_key_names_file_product_and_key(tmp_path):
    p = _user_file(tmp_path, FM_X.replace("ki1 = 0.0", "ki1 = 1.5"))
    with pytest.raises(ValueError, match=re.escape(
            f"{p}: product 'FM-X' key 'ki1' = 1.5 is outside the accepted range [0, 1]")):
        torcreep.load_catalogue(p)
    p = _user_file(tmp_path, FM_X.replace("km = 1e-4", "km = -1e-4"))
    with pytest.raises(ValueError, match=re.escape(
            f"{p}: product 'FM-X' key 'km' = -0.0001 is outside the accepted range > 0 kg")):
        torcreep.load_catalogue(p)


def test_bad_unit_and_bad_toml(tmp_path):
    p = _user_file(tmp_path, FM_X, units='[units]\nkm = "lb"\n')
    with pytest.raises(ValueError, match=re.escape(
            f"{p}: [units] km = 'lb' is not accepted; accepted units: 'kg', 'g'")):
        torcreep.load_catalogue(p)
    bad = tmp_path / "bad.toml"
    bad.write_text("[products\n")
    with pytest.raises(ValueError, match=re.escape(f"catalogue_file '{bad}' is not valid TOML: ")):
        torcreep.load_catalogue(bad)


def test_unknown_product_lists_the_known_ones():
    with pytest.raises(ValueError, match=re.escape(
            "product = 'FM-Z' is not in the catalogue (products.toml); "
            "known products: FM-A, FM-B, TOR-oil, TOR-grease, TOR-hybrid")):
        torcreep.get_product("FM-Z")
