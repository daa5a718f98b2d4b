"""Coverage of the intervals on the tests' own independent generator (issue 20 point 3).

    python bench/bench_coverage.py [--cases 200] [--seeds 20] [--only diagnosis|calibration]

Logs come from tests/blind_cases.py (the suite's own re-implementation of the model from
the equations, independent of torcreep.diagnosis and of torcreep/calibration/synthetic.py),
with two departures from the model the fit assumes:

- AR(1) measurement noise, x_t = phi x_(t-1) + e_t, phi drawn in [0, 0.7] per log
  (marginal standard deviation 0.005 for the diagnosis, 0.01 for the calibration);
- a second reading of Kalker's c11 (KALKER_READING: 1 % stiffer), which moves the clean
  adhesion by 0.3 % on the twin-disc (0.15 % full-scale, up to 0.8 % at the smallest
  creepage), as the issue's blind generator did (about 0.3 %).

Diagnosis: each case hides one effect with truths drawn at random (drift, mass scale,
gain and offset, consumption exponents, falling friction on the full-scale rig) in a
twin-disc or full-scale log of 2400 cycles; a parameter counts as covered when the case
names its candidate and the 95 % interval holds the truth (a case that does not name it
counts every parameter as not covered). Calibration: four Table 6 conditions of FM-A and
of TOR-hybrid per seed, calibrated from a start a factor 2 from the truth in every mass;
a parameter counts as covered when the truth lies within +-2 standard errors (in the
fitted scale) of the estimate; a parameter fixed "not identifiable" counts as covered
when its truth is its fixed value (k0 = 0) and not otherwise (FM-A's cap kx0 fixed at
1 kg is a miss); the rig factor, held at 5 by the protocol, is not counted.

Prints the coverage table, CPU seconds and the load average.
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

import blind_cases as bc  # noqa: E402

#: The second reading of Kalker's c11: the table read 1 % stiffer than torcreep reads it.
KALKER_READING = float(os.environ.get("COVERAGE_KALKER", "1.01"))


def _cpu() -> float:
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


#: AR(1) noise of marginal standard deviation sd (the suite's generator's).
ar1 = bc.ar1_noise


class other_kalker:
    """Context: the blind generator reads Kalker's c11 ``KALKER_READING`` times stiffer."""

    def __enter__(self):
        self._old = bc._c11
        bc._c11 = lambda ratio: self._old(ratio) * KALKER_READING
        return self

    def __exit__(self, *exc):
        bc._c11 = self._old


# --- diagnosis ------------------------------------------------------------------------------

def diagnosis_case(i: int):
    """(kind, effects, truths) of case ``i``: one effect, truths drawn from a seeded rng."""
    rng = np.random.default_rng(1000 + i)
    family = ("drift", "mass_scale", "gain", "exps", "falling")[i % 5]
    kind = "full-scale" if family == "falling" else ("twin-disc", "full-scale")[rng.integers(2)]
    if family == "drift":
        d, nd = rng.uniform(0.03, 0.08), rng.uniform(200.0, 1200.0)
        return kind, {"drift": (d, nd)}, {("clean_friction_drift", "drift"): d,
                                          ("clean_friction_drift", "drift_cycles"): nd}
    if family == "mass_scale":
        s = rng.uniform(0.35, 0.7)
        return kind, {"mass_scale": s}, {("applied_mass_scale", "mass_scale"): s}
    if family == "gain":
        g, o = rng.uniform(1.08, 1.25), rng.uniform(-0.01, 0.01)
        return kind, {"gain": (g, o)}, {("measurement_gain", "gain"): g,
                                        ("measurement_gain", "offset"): o}
    if family == "exps":
        ep, ec = rng.uniform(1.8, 3.0), rng.uniform(0.3, 0.7)
        return "twin-disc", {"exps": (ep, ec)}, {
            ("consumption_nonlinearity", "exp_pressure"): ep,
            ("consumption_nonlinearity", "exp_creepage"): ec}
    A, B = rng.uniform(0.35, 0.6), rng.uniform(1.0, 2.5)
    return kind, {"falling": (A, B)}, {("falling_friction", "polach_A"): A,
                                       ("falling_friction", "polach_B"): B}


def run_diagnosis_case(i: int, folder: Path, n: int = 2400) -> list:
    """[(family, parameter, covered, (low, high), truth)] of case ``i``."""
    from torcreep.diagnosis.diagnose import diagnose
    from torcreep.diagnosis.measured import load_experiment

    kind, effects, truths = diagnosis_case(i)
    rng = np.random.default_rng(5000 + i)
    phi = rng.uniform(0.0, 0.7)
    with other_kalker():
        csv, toml, _, _ = bc.make_rig_case(bc.Case(f"c{i}", kind, effects, noise=0.0, n=n,
                                                   covariates=(), seed=i), folder)
    exp = load_experiment(csv, toml)
    exp.data["mu"] = exp.data["mu"] + ar1(rng, len(exp.data["mu"]), 0.005, phi)
    d = diagnose(exp, level=0.95)
    if os.environ.get("COVERAGE_NOTES"):
        print(d.notes)
    out = []
    for (name, param), truth in truths.items():
        fit = next((a for a in d.accepted if a.name == name), None)
        iv = fit.intervals.get(param) if fit is not None and fit.intervals else None
        ok = iv is not None and iv[0] <= truth <= iv[1]
        out.append((name, param, bool(ok), iv, truth, phi))
    return out


# --- calibration ----------------------------------------------------------------------------

def suros_truth(p, condition, n: int, rig: float = bc.RIG_FACTOR, speed: float = 0.98):
    """(cycle, adhesion) of a SUROS log of ``condition`` for product ``p``: Eq. 10 cycle by
    cycle (bc.consumption, bc.friction with ``p``), Polach's clean curve from bc."""
    dry, every = 1000, 3000
    applied = np.zeros(n)
    applied[np.arange(dry, n, every)] = condition.dose
    p0 = condition.p0
    a = 2.0 * (bc.R_DISC / 2.0) * p0 / bc.E_STAR
    Q = math.pi * a * bc.W_DISC * p0 / 2.0
    b = 2.0 * bc.W_DISC / math.pi
    f_p, f_c = bc.factors(np.full(n, math.pi * p0 / 4.0), np.full(n, condition.creepage), None, p)
    mu_c = bc.MU_CLEAN
    m, m0 = 0.0, 0.0
    ratio = np.empty(n)
    for j in range(n):
        if applied[j] > 0:
            m += applied[j] * rig
            m0 = applied[j] * rig
        ratio[j] = bc.friction(m, mu_c, p) / mu_c
        m -= bc.consumption(m, m0, f_p[j], f_c[j], p)
    clean = bc.polach_adhesion(np.array([Q]), np.array([speed]), np.array([condition.creepage]),
                               np.array([a]), np.array([b]), mu_c)[0]
    return applied, clean * ratio


def calibration_logs(product: str, seed: int, n: int):
    from torcreep.calibration.synthetic import table6_conditions
    from torcreep.diagnosis.measured import META_DEFAULTS, Experiment
    from torcreep.products.catalogue import get_product

    p = get_product(product)
    rng = np.random.default_rng(9000 + seed)
    logs = []
    for c in table6_conditions(product):
        with other_kalker():
            applied, truth = suros_truth(p, c, n)
        phi = rng.uniform(0.0, 0.7)
        data = {"cycle": np.arange(n, dtype=float), "mu": truth + ar1(rng, n, 0.01, phi),
                "creepage": np.full(n, c.creepage), "p0": np.full(n, c.p0),
                "speed": np.full(n, 0.98), "applied_mass": applied}
        meta = dict(META_DEFAULTS)
        meta.update(kind="twin-disc", product=product, mu_clean=bc.MU_CLEAN,
                    polach_kA=bc.KA, polach_kS=bc.KS, polach_A=1.0, polach_B=1.0,
                    disc_radius=bc.R_DISC, disc_width=bc.W_DISC, E=bc.E, nu=bc.NU,
                    rig_factor=bc.RIG_FACTOR)
        logs.append((c.label, Experiment("twin-disc", meta, data, [])))
    return p, logs


def run_calibration_seed(product: str, seed: int, n: int = 7000) -> list:
    """[(product, parameter, covered, z)] of one seed."""
    from torcreep.calibration.calibrate import calibrate

    p, logs = calibration_logs(product, seed, n)
    rng = np.random.default_rng(seed)
    start = {k: getattr(p, k) * 2.0 ** rng.choice([-1, 1])
             for k in ("km1", "km2", "km") if 0 < getattr(p, k) < 1}
    r = calibrate(logs, "X", starts=[start])
    out = []
    for k in r.free:
        s = r.specs[k]
        tv = getattr(p, k) if k != "rig_factor" else bc.RIG_FACTOR
        if s.log and tv <= 0:
            out.append((product, k, False, math.inf))
            continue
        z = (s.to_x(r.values[k]) - s.to_x(tv)) / r.stderr_scaled[k]
        out.append((product, k, bool(abs(z) <= 2.0), float(z)))
    for k, f in r.fixed.items():
        if k == "rig_factor" or (k in ("ki1", "ki2", "kx", "kx0") and getattr(p, k) in (0.0, 1.0)):
            continue  # held by the protocol, or off in the product and fixed off
        tv = getattr(p, k)
        out.append((product, k, bool(math.isclose(f.value, tv, rel_tol=1e-9, abs_tol=1e-300)),
                    math.nan))
    return out


def _table(rows, key):
    groups = {}
    for r in rows:
        groups.setdefault(key(r), []).append(r[2])
    for g, v in sorted(groups.items()):
        print(f"  {str(g):<48}{sum(v):>5}/{len(v):<5}{100 * sum(v) / len(v):>7.1f} %")
    tot = [r[2] for r in rows]
    if tot:
        print(f"  {'all':<48}{sum(tot):>5}/{len(tot):<5}{100 * sum(tot) / len(tot):>7.1f} %")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", type=int, default=200, help="diagnosis cases")
    ap.add_argument("--first", type=int, default=0, help="first diagnosis case")
    ap.add_argument("--seeds", type=int, default=20, help="calibration seeds per product")
    ap.add_argument("--products", default="FM-A,TOR-hybrid", help="calibration products")
    ap.add_argument("--only", choices=("diagnosis", "calibration"))
    ap.add_argument("--work", default="/tmp/torcreep_coverage")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    print(f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
    if args.only != "calibration":
        rows, c0 = [], _cpu()
        for i in range(args.first, args.first + args.cases):
            folder = Path(args.work) / f"d{i}"
            folder.mkdir(parents=True, exist_ok=True)
            got = run_diagnosis_case(i, folder)
            rows += got
            for name, param, ok, iv, truth, phi in got:
                ivs = f"[{iv[0]:.5g}, {iv[1]:.5g}]" if iv else "not named"
                print(f"case {i:4d} phi {phi:.2f} {name}.{param} truth {truth:.5g} {ivs} "
                      f"{'in' if ok else 'OUT'}", flush=True)
        print(f"diagnosis: 95 % intervals holding the truth, {args.cases} cases "
              f"({_cpu() - c0:.0f} s CPU, load average {os.getloadavg()[0]:.1f})")
        _table(rows, lambda r: f"{r[0]}.{r[1]}")
    if args.only != "diagnosis":
        rows, c0 = [], _cpu()
        products = args.products.split(",")
        for product in products:
            for seed in range(args.seeds):
                t0 = time.process_time()
                got = run_calibration_seed(product, seed)
                rows += got
                print(f"{product} seed {seed}: " + ", ".join(
                    f"{k} {'' if ok else 'OUT '}{z:+.2f}" for _, k, ok, z in got)
                    + f" ({time.process_time() - t0:.0f} s CPU)", flush=True)
        print(f"calibration: truth within +-2 SE, {args.seeds} seeds x {len(products)} products "
              f"({_cpu() - c0:.0f} s CPU, load average {os.getloadavg()[0]:.1f})")
        _table(rows, lambda r: f"{r[0]} {r[1]}")


if __name__ == "__main__":
    main()
