"""Our μ* against derivative-free search on the same objective (issue 13, item 6; the paper's own
future work names genetic algorithms and particle swarms).

    python bench/bench_derivative_free.py [CONFIG] [--N 500] [--t-f T] [--budget S] [--seed 0]

The objective is the certified threshold μ_c(k) of :func:`minmaxpid.synthesis.certified_threshold`
(the least μ at which the maximiser's problem at gains k has a concave maximum) over θ = log k in
the box |θ − log k0| ≤ log 100, k0 the problem's initial gains. Gains the loop cannot take (an
unstable step, no concave maximum at any μ tried) score 10¹², as in our own search.

Ours: the robust synthesis's route to μ* — the threshold descent from k0 then
:func:`~minmaxpid.synthesis.smallest_mu` (L-BFGS-B with the envelope-theorem gradient, warm
starts) — timed from a compiled process. Each derivative-free optimiser then gets the same wall
time (or ``--budget`` seconds, whichever is larger), the same box, the same seed and k0 as its
start, and evaluates μ_c cold at every point it asks for:

- CMA-ES (nevergrad's ``CMA``, σ₀ = 1 in log k),
- differential evolution, a genetic algorithm (nevergrad's ``TwoPointsDE``, and SciPy's
  ``differential_evolution`` stopped by a callback at the budget),
- particle swarm (nevergrad's ``PSO``).

Printed per method: the best certified μ_c, evaluations, seconds, and its distance to ours. The
issue's bar: ours must not be beaten by more than 1 %; the exit code is 1 if it is.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

REFUSED = 1e12
BOX = math.log(100.0)


class OutOfBudget(Exception):
    """The method's wall time is spent."""


class Objective:
    """log μ_c(exp θ), cold at every point; records the best certified value and the time."""

    def __init__(self, fn, budget_s: float):
        self.fn, self.budget_s = fn, budget_s
        self.best, self.best_theta, self.evaluations = math.inf, None, 0
        self.t0 = time.perf_counter()
        self.last_start = self.refused_at = None  # s after t0: the last evaluation, the first refusal

    def over(self) -> bool:
        return time.perf_counter() - self.t0 >= self.budget_s

    def __call__(self, theta) -> float:
        if self.over():
            if self.refused_at is None:
                self.refused_at = time.perf_counter() - self.t0
            raise OutOfBudget
        self.last_start = time.perf_counter() - self.t0
        theta = np.asarray(theta, dtype=np.float64)
        self.evaluations += 1
        mu = self.fn(theta)
        if mu < self.best:
            self.best, self.best_theta = mu, theta.copy()
        return math.log(mu)


def run_nevergrad(name: str, objective: Objective, theta0, seed: int) -> None:
    import nevergrad as ng

    param = ng.p.Array(init=np.asarray(theta0, dtype=np.float64))
    param.set_bounds(theta0 - BOX, theta0 + BOX, method="clipping")
    if name == "CMA":
        param.set_mutation(sigma=1.0)
    param.random_state = np.random.RandomState(seed)
    opt = ng.optimizers.registry[name](parametrization=param, budget=10**9, num_workers=1)
    try:
        while True:
            cand = opt.ask()
            opt.tell(cand, objective(cand.value))
    except OutOfBudget:
        pass


def run_scipy_de(objective: Objective, theta0, seed: int) -> None:
    import scipy.optimize

    bounds = list(zip(theta0 - BOX, theta0 + BOX))
    try:  # the budget is checked at every evaluation (a generation is 15 × n_k of them)
        scipy.optimize.differential_evolution(objective, bounds, x0=theta0, seed=seed,
                                              polish=False, maxiter=10**6, tol=0.0)
    except OutOfBudget:
        pass


METHODS = {
    "CMA-ES (nevergrad CMA)": lambda o, t, s: run_nevergrad("CMA", o, t, s),
    "differential evolution (nevergrad TwoPointsDE)":
        lambda o, t, s: run_nevergrad("TwoPointsDE", o, t, s),
    "differential evolution (scipy)": run_scipy_de,
    "particle swarm (nevergrad PSO)": lambda o, t, s: run_nevergrad("PSO", o, t, s),
}


def make_mu_c(game):
    """θ → μ_c(exp θ) (cold start; refused points score REFUSED)."""
    from minmaxpid.discretize.stability import UnstableStepError
    from minmaxpid.synthesis.certified import certified_threshold

    def mu_c(theta):
        try:
            r = certified_threshold(game, np.exp(theta), rtol=1e-6)
        except (ValueError, UnstableStepError, FloatingPointError):
            return REFUSED
        return r.mu_c if math.isfinite(r.mu_c) else REFUSED

    return mu_c


def ours(game, iterations: int):
    from minmaxpid.synthesis.initialise import descend_threshold
    from minmaxpid.synthesis.smallest_mu import smallest_mu

    t0 = time.perf_counter()
    descent = descend_threshold(game)
    res = smallest_mu(game, descent.k, max_iterations=iterations)
    return res, time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config", nargs="?", default=str(ROOT / "examples/paper.toml"))
    ap.add_argument("--N", type=int, default=500)
    ap.add_argument("--t-f", type=float, default=None)
    ap.add_argument("--budget", type=float, default=0.0,
                    help="seconds per derivative-free method (default: our wall time)")
    ap.add_argument("--iterations", type=int, default=30, help="our L-BFGS-B iterations")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--methods", nargs="*", default=list(METHODS), choices=list(METHODS),
                    metavar="METHOD")
    args = ap.parse_args(argv)

    import os

    import minmaxpid as mmp
    from minmaxpid.synthesis import Game

    problem = mmp.load_problem(args.config)
    t_f = problem.horizon.t_f if args.t_f is None else args.t_f
    problem = problem.replace(horizon=mmp.Horizon(t_f, args.N))
    game = Game.from_preset(problem, "robust")
    theta0 = np.log(np.asarray(problem.k0, dtype=np.float64))
    mu_c = make_mu_c(game)
    print(f"{args.config}: N = {args.N}, t_f = {t_f} s, {os.cpu_count()} cores, seed {args.seed}", flush=True)
    t = time.perf_counter()
    mu0 = mu_c(theta0)  # compiles the objective before anything is timed
    print(f"μ_c at the initial gains: {mu0:.6g} (compile + first evaluation {time.perf_counter() - t:.1f} s)")

    res, t_ours = ours(game, args.iterations)
    budget = max(args.budget, t_ours)
    print(f"ours (threshold descent + L-BFGS-B): μ* = {res.mu:.6g} in {t_ours:.1f} s, "
          f"{res.evaluations} μ_c evaluations, {res.status}")
    print(f"derivative-free budget per method: {budget:.1f} s\n")
    rows = [("ours", res.mu, res.evaluations, t_ours)]

    def line(name, mu, n, s):  # printed as each method ends: a long run keeps what it has
        print(f"{name:48s} {mu:10.6g} {n:6d} {s:7.1f} {mu / res.mu - 1:+8.2%}", flush=True)

    print(f"{'method':48s} {'best μ_c':>10s} {'evals':>6s} {'time/s':>7s} {'vs ours':>8s}")
    line(*rows[0])
    for name in args.methods:
        objective = Objective(mu_c, budget)
        METHODS[name](objective, theta0, args.seed)
        rows.append((name, objective.best, objective.evaluations,
                     time.perf_counter() - objective.t0))
        line(*rows[-1])
    best_df = min(mu for _, mu, _, _ in rows[1:]) if len(rows) > 1 else math.inf
    beaten = best_df < res.mu * (1 - 0.01)
    print(f"\nbest derivative-free / ours − 1 = {best_df / res.mu - 1:+.2%}: "
          + ("OURS IS BEATEN BY MORE THAN 1 %" if beaten else "ours is not beaten by more than 1 %"))
    return 1 if beaten else 0


if __name__ == "__main__":
    raise SystemExit(main())
