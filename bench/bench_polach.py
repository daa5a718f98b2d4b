"""Polach creep force throughput, scalar and vectorised (contacts per second).

    python bench/bench_polach.py
"""

from __future__ import annotations

import time

import numpy as np

import torcreep

E, NU = 210e9, 0.3


def rate(fn, n_items, min_time=0.5):
    reps, t = 0, 0.0
    t0 = time.perf_counter()
    while t < min_time:
        fn()
        reps += 1
        t = time.perf_counter() - t0
    return n_items * reps / t


def main() -> None:
    ell = torcreep.hertz_ellipse(80e3)
    c = torcreep.kalker_coefficients(ell.a / ell.b, NU)
    G = torcreep.shear_modulus(E, NU)
    rng = np.random.default_rng(1)
    rows = []
    for n in (1, 100, 10_000, 1_000_000):
        Q = rng.uniform(40e3, 120e3, n)
        v = rng.uniform(1, 40, n)
        cx = rng.uniform(-0.05, 0.05, n)
        cy = rng.uniform(-0.01, 0.01, n)
        sp = rng.uniform(-1, 1, n)
        vec = rate(lambda: torcreep.polach_creep_force_vec(Q, v, cx, cy, sp, ell.a, ell.b, *c, G), n)
        vec_nc = rate(lambda: torcreep.polach_creep_force_vec(Q, v, cx, cy, sp, ell.a, ell.b, *c, G,
                                                              check=False), n)
        rows.append((n, vec, vec_nc))
    m = 2000
    Q = rng.uniform(40e3, 120e3, m)
    args = [(float(Q[i]), 10.0, 0.01, 0.001, 0.1) for i in range(m)]

    def scalar(check=True):
        for a in args:
            torcreep.polach_creep_force(*a, ell.a, ell.b, *c, G, check=check)

    def jacobian(check=True):
        for a in args:
            torcreep.polach_creep_force_jacobian(*a, ell.a, ell.b, *c, G, check=check)

    s = rate(scalar, m)
    s_nc = rate(lambda: scalar(False), m)
    j, j_nc = rate(jacobian, m), rate(lambda: jacobian(False), m)
    print("Polach creep force throughput (contacts per second), one core")
    print(f"{'path':<34}{'contacts/call':>14}{'checked':>14}{'unchecked':>14}")
    print(f"{'scalar (math module)':<34}{1:>14}{s:>14.3g}{s_nc:>14.3g}")
    print(f"{'scalar forces + Jacobian':<34}{1:>14}{j:>14.3g}{j_nc:>14.3g}")
    for n, vc, vnc in rows:
        print(f"{'vectorised (numpy)':<34}{n:>14}{vc:>14.3g}{vnc:>14.3g}")
    # creep stiffness at the defaults (WheelRailGeometry, Q 80 kN, v 10 m/s, clean rail)
    k = -torcreep.tor_creep_force_jacobian(80e3, 10.0, 0.0, 0.0, 0.0, 0.58, ell.a, ell.b).dFx_dcx
    print(f"creep stiffness dFx/dcx at cx -> 0: {k:.4g} N; explicit coupling to a wheel "
          f"(J 100 kg m^2, R 0.46 m, v 10 m/s) stable for h < 2 J v/(R^2 k) = "
          f"{2 * 100.0 * 10.0 / (0.46 ** 2 * k) * 1e3:.3g} ms")


if __name__ == "__main__":
    main()
