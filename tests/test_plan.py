"""`torcreep plan`: the planner finds the optimum a brute-force grid search finds; bad targets
are one-line errors.

The brute force here builds each scenario with torcreep.sim.field directly (not through the
study file), runs simulate_field and applies the target with its own code.
"""

import json
import math

import numpy as np
import pytest

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

from torcreep.cli import main  # noqa: E402

PLAN = """
[study]
name = "known optimum"

[base.track]
length = 60.0

[base.traffic]
passes = 41

[plan]
product = "FM-A"
band = [0.28, 0.42]
zones = [[10, 40]]
share = 0.7
passes = [11, 0]
dose = ["0.06 g", "0.41 g"]
dose_steps = 8
every = [1, 6]
refine = 0
"""


def _brute_force():
    """Every grid point: (g per 1000 axles, share in band, every, dose kg)."""
    from torcreep.products.catalogue import get_product
    from torcreep.sim.field import Applicator, FieldScenario, Traffic, simulate_field

    out = []
    for every in range(1, 7):
        for dose_g in np.linspace(0.06, 0.41, 8):
            sc = FieldScenario(get_product("FM-A"), Applicator(dose_g * 1e-3, every=every),
                               Traffic(41), 60.0)
            r = simulate_field(sc, keep="all")
            zone = (sc.x >= 10) & (sc.x <= 40)
            z = r.mu[10:, zone]  # axles 11..41
            share = np.mean(np.all((z >= 0.28) & (z <= 0.42), axis=1))
            out.append((r.ledger["dispensed_kg"] / 41 * 1e6, share, every, dose_g * 1e-3))
    return out


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    d = tmp_path_factory.mktemp("plan")
    (d / "plan.toml").write_text(PLAN)
    code = main(["plan", str(d / "plan.toml"), "--out", str(d / "out"), "--scheduler", "inprocess",
                 "--no-progress"])
    return d, code


def test_planner_finds_the_brute_force_optimum(planned):
    d, code = planned
    assert code == 0
    grid = _brute_force()
    feasible = sorted((g, -s, -e, dose) for g, s, e, dose in grid if s >= 0.7)
    best, runner_up = feasible[0], feasible[1]
    # the optimum is strict (1.4 % less product than the next feasible point), so the
    # comparison does not hang on round-off
    assert runner_up[0] > best[0] * 1.01
    doc = json.loads((d / "out" / "plan.json").read_text())
    assert doc["feasible"] and doc["evaluated"] == 48
    c = doc["choice"]
    assert c["every"] == -best[2]
    assert c["dose_kg"] == pytest.approx(best[3], rel=1e-12)  # "0.26 g" vs linspace's 0.26
    assert c["product_g_per_1000_axles"] == pytest.approx(best[0], rel=1e-12)
    assert c["share_in_band"] == pytest.approx(-best[1], abs=1e-15)  # a count of axles / 31
    for png in ("feasible.png", "tradeoff.png"):
        assert (d / "out" / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # every grid point's share agrees with the brute force
    import csv

    with open(d / "out" / "points.csv") as fh:
        points = {(int(r["every"]), round(float(r["dose_kg"]) * 1e7)): float(r["share_in_band"])
                  for r in csv.DictReader(fh)}
    for g, s, e, dose in grid:
        assert points[(e, round(dose * 1e7))] == pytest.approx(s, abs=1e-15)


def test_refinement_uses_no_more_product_and_still_meets_the_target(planned):
    d, _ = planned
    code = main(["plan", str(d / "plan.toml"), "--out", str(d / "out"), "--scheduler", "inprocess",
                 "--refine", "2", "--no-progress"])
    assert code == 0
    c = json.loads((d / "out" / "plan.json").read_text())["choice"]
    grid_best = min(g for g, s, e, dose in _brute_force() if s >= 0.7)
    assert c["product_g_per_1000_axles"] <= grid_best
    from torcreep.products.catalogue import get_product
    from torcreep.sim.field import Applicator, FieldScenario, Traffic, simulate_field

    sc = FieldScenario(get_product("FM-A"), Applicator(c["dose_kg"], every=c["every"]),
                       Traffic(41), 60.0)
    z = simulate_field(sc, keep="all").mu[10:, (sc.x >= 10) & (sc.x <= 40)]
    assert np.mean(np.all((z >= 0.28) & (z <= 0.42), axis=1)) >= 0.7


@pytest.mark.parametrize("args,message", [
    (["--band", "0.35,0.25"], "band = [0.35, 0.25] is empty: accepted low < high"),
    (["--zones", "200-600"], "zones[0] = [200, 600] m is off the track (0 to 60 m from the applicator)"),
    (["--zones", "30-31"], "zones = [[30.0, 31.0]] m hold no track point (points every 2.89 m)"),
    (["--band", "0.6,0.7"], "band = [0.6, 0.7] lies above mu_clean = 0.58: no dose gives that friction"),
    (["--dose", "0.4 g,0.1 g"], "dose = ['0.4 g', '0.1 g'] is empty: accepted lowest <= highest"),
    (["--share", "1.5"], "share = 1.5 is outside the accepted range (0, 1]"),
])
def test_bad_targets_are_one_line_errors(tmp_path, capsys, args, message):
    (tmp_path / "plan.toml").write_text(PLAN)
    code = main(["plan", str(tmp_path / "plan.toml"), "--out", str(tmp_path / "out"),
                 "--scheduler", "inprocess", *args])
    err = capsys.readouterr().err
    assert code == 1
    assert err == f"torcreep plan: error: {message}\n"
    assert not (tmp_path / "out").exists()  # nothing ran


def test_no_feasible_choice_says_so(tmp_path, capsys):
    (tmp_path / "plan.toml").write_text(PLAN.replace("dose_steps = 8", "dose_steps = 2")
                                        .replace("every = [1, 6]", "every = [5, 6]"))
    code = main(["plan", str(tmp_path / "plan.toml"), "--out", str(tmp_path / "out"),
                 "--scheduler", "inprocess", "--share", "1.0", "--no-progress"])
    assert code == 3
    doc = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert not doc["feasible"] and doc["choice"] is None
    assert doc["message"].startswith("no dose from 0.06 g to 0.41 g every 5 to 6 axles keeps "
                                     "friction in [0.28, 0.42] for 100% of the axles; the best is ")
    assert math.isfinite(doc["evaluated"])
