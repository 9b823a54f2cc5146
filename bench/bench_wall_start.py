"""Benchmark of the wall solve's first barrier weight (issue 13, item 5), side by side in one run.

    python bench/bench_wall_start.py [--N 500] [--factors 1.1 1.3 1.7 2.5 4 7]

The robustness–performance curve's chain (μ = f·μ*, each point from the one below, the first
from μ*'s point) is solved twice in this process: with the barrier's first weight at the start's
KKT error (:func:`minmaxpid.synthesis.interior.kkt_error`, as the product does) and with it at
ρ = 10⁻² whatever the start (as before). For each point it prints the barrier's first weight,
its iterations, the time, J* and the status of both, and the ratio of the chain's times. The
first point is solved once untimed before both, so that neither chain pays for tracing. μ*'s point is the synthesis's (run up to the curve and stopped; with the
default N = 500 there is no coarse grid, a few minutes on two cores).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_curve_watch import paper_mu_star  # noqa: E402
from minmaxpid.synthesis import constrained, curve as curve_mod, interior  # noqa: E402


def _chain(game, start, mu_star, options, factors, solves):
    out, warm = [], start
    for f in factors:
        t = time.perf_counter()
        pt = curve_mod.curve_point(game, f * mu_star, warm, options)
        ip = solves[-1] if solves else None
        out.append((f, time.perf_counter() - t, pt, ip))
        solves.clear()
        if pt.status in ("converged", "not converged"):
            warm = (pt.saddle.k, pt.saddle.delta, pt.saddle.phi)
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, default=500)
    ap.add_argument("--factors", type=float, nargs="+", default=[1.1, 1.3, 1.7, 2.5, 4.0, 7.0])
    args = ap.parse_args(argv)
    kw = paper_mu_star(args.N)
    game, start, mu_star, options = kw["game"], kw["start"], kw["mu_star"], kw["options"]
    solves, barrier, error = [], constrained.barrier_newton, interior.kkt_error

    def recorded(*a, **k):
        solves.append(barrier(*a, **k))
        return solves[-1]

    constrained.barrier_newton = recorded
    try:
        curve_mod.curve_point(game, args.factors[0] * mu_star, start, options)  # traces
        solves.clear()
        warm = _chain(game, start, mu_star, options, args.factors, solves)
        interior.kkt_error = lambda *a: math.inf  # the first weight whatever the start
        cold = _chain(game, start, mu_star, options, args.factors, solves)
    finally:
        constrained.barrier_newton, interior.kkt_error = barrier, error
    print("| f | first weight | barrier iterations | s | J* | status |")
    print("|---|---|---|---|---|---|")
    for (f, s1, p1, i1), (_, s2, p2, i2) in zip(warm, cold):
        for s, p, ip in ((s1, p1, i1), (s2, p2, i2)):
            first = "–" if ip is None or not ip.history else f"{ip.history[0][0]:g}"
            its = "–" if ip is None else ip.iterations
            print(f"| {f:g} | {first} | {its} | {s:.1f} | {p.J:.10g} | {p.status} |")
    t1, t2 = sum(x[1] for x in warm), sum(x[1] for x in cold)
    n1 = sum(x[3].iterations for x in warm if x[3] is not None)
    n2 = sum(x[3].iterations for x in cold if x[3] is not None)
    print(f"chain: {t1:.1f} s and {n1} barrier iterations from the start's KKT error, against "
          f"{t2:.1f} s and {n2} from ρ = 1e-2: {t2 / t1:.2f}× ({n2 / max(n1, 1):.2f}× in iterations)")


if __name__ == "__main__":
    main()
