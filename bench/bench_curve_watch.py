"""Benchmark of the curve's branch test as the wall solve runs (issue 13, item 5), side by side.

    python bench/bench_curve_watch.py [--N 2000] [--factors 1.01 1.1]

The first points of the robustness–performance curve (μ = f·μ*, f = 1.01 and 1.1, each from
μ*'s point) are solved twice in this process: with the branch tested at the wall solve's
iterates ``curve.WATCH`` as it runs (the solve stops at the first tested iterate off the
branch), and with the test only after the solve, as before. It prints each point's time, J*,
status and the iterate reported, and the ratio; the points must agree bit for bit.

μ*'s point is the one :func:`minmaxpid.synthesis.synthesize` hands to the curve (the synthesis is
run up to there and stopped: several minutes at N = 2000). The compilation cache is on. The
first solve in the process (the tested one at the first factor) also pays for tracing the wall
gradients (tens of seconds): its ratio understates the gain.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from minmaxpid import Horizon, enable_compilation_cache, load_problem  # noqa: E402
from minmaxpid.synthesis import SynthesisOptions, curve as curve_mod, curve_run, synthesize  # noqa: E402


class _Captured(BaseException):
    def __init__(self, kwargs):
        self.kwargs = kwargs


def mu_star_point(problem):
    """The curve's keyword arguments at the synthesis's μ* (game, start, mu_star, options)."""
    original = curve_run.CurveRun._kwargs

    def capture(self, smallest):
        raise _Captured(original(self, smallest))

    curve_run.CurveRun._kwargs = capture
    try:
        synthesize(problem, "robust", dataclasses.replace(SynthesisOptions.from_problem(problem),
                                                          workers=2))
    except _Captured as got:
        return got.kwargs
    finally:
        curve_run.CurveRun._kwargs = original
    raise RuntimeError("the synthesis reached no curve (no μ*)")


def paper_mu_star(N: int):
    """The paper's experiment on N steps (compilation cache on) and the curve's keyword arguments
    at its synthesis's μ*, printing the core count, N, μ* and the seconds to it."""
    enable_compilation_cache()
    problem = load_problem(ROOT / "examples/paper.toml")
    problem = problem.replace(horizon=Horizon(problem.horizon.t_f, N))
    print(f"cores: {os.cpu_count()}, N = {N}")
    t = time.perf_counter()
    kw = mu_star_point(problem)
    print(f"μ* = {kw['mu_star']:.8g} ({time.perf_counter() - t:.0f} s)")
    return kw


def _untested(self, i, k, J):  # the branch tested only after the solve, as before
    return True


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, default=2000)
    ap.add_argument("--factors", type=float, nargs="+", default=[1.01, 1.1])
    args = ap.parse_args(argv)
    kw = paper_mu_star(args.N)
    game, start, mu_star, options = kw["game"], kw["start"], kw["mu_star"], kw["options"]
    watched = curve_mod._BranchWatch.__call__
    print("| f | branch test | s | J* | status | reason |")
    print("|---|---|---|---|---|---|")
    for f in args.factors:
        got = {}
        for name, call in (("as the solve runs", watched), ("after the solve", _untested)):
            curve_mod._BranchWatch.__call__ = call
            try:
                t = time.perf_counter()
                pt = curve_mod.curve_point(game, f * mu_star, start, options)
                got[name] = (time.perf_counter() - t, pt)
            finally:
                curve_mod._BranchWatch.__call__ = watched
            s, pt = got[name]
            print(f"| {f:g} | {name} | {s:.1f} | {pt.J:.10g} | {pt.status} | "
                  f"{pt.saddle.reason[:90]} |", flush=True)
        (s1, p1), (s2, p2) = got.values()
        same = p1.J == p2.J and bool((p1.k == p2.k).all())
        print(f"  f = {f:g}: {s2 / s1:.2f}× faster with the test as the solve runs; the same point: "
              f"{same}")


if __name__ == "__main__":
    main()
