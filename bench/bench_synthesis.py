"""Benchmark of the synthesis (issue 3, item 8), measured side by side in one run.

    python bench/bench_synthesis.py [--quick]

1. Time per Newton iteration — the structured O(N) step (one Riccati sweep: rollout, exact stage
   derivatives, costates, backward sweep, stage-0 solve, forward pass) against the dense one
   (``jax.hessian`` of the whole J and a symmetric indefinite solve) at N = 100, 200, 400; the
   structured one also at 2000 and 4000. Ratio, and the growth exponent in N from a log–log fit.
   The dense step at N = 2000 is extrapolated from its measured exponent.
2. One Lanczos step of the wall (an O(N) solve with the maximiser's block at a shift σ): the
   block factorised afresh for each right-hand side (``riccati.solve_block``) against the
   factorisation reused (``riccati.solve_factored``), at N = 500 and 2000, and their ratio.
3. Wall time of the full synthesis ``minmaxpid tune examples/paper.toml --no-validate`` (robust
   preset): cold (a fresh process with an empty persistent compilation cache), from the cache
   (a second fresh process) and warm (the same call again in-process).

Times are medians of repeated warm calls unless marked cold; the machine's core count is printed.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from minmaxpid import Horizon, load_problem  # noqa: E402
from minmaxpid._jax import jax, jnp  # noqa: E402
from minmaxpid.synthesis import Game, riccati, synthesize  # noqa: E402
from minmaxpid.synthesis.game import dense_newton_step  # noqa: E402

TAU = 1e-3  # the paper's experiment: t_f = 2 s at N = 2000


def _game(N):
    problem = load_problem(ROOT / "examples/paper.toml").replace(horizon=Horizon(TAU * N, N))
    return Game.from_preset(problem, "robust")


def _point(game, seed=0):
    p = game.problem
    rng = np.random.default_rng(seed)
    k = jnp.asarray(p.k0 * (1 + 0.05 * rng.standard_normal(p.loop.n_k)))
    delta = jnp.asarray(0.01 * rng.standard_normal(p.loop.n_x))
    phi = jnp.asarray(0.01 * rng.standard_normal((p.horizon.N, p.loop.n_phi)))
    return (p.scheme, p.weights, jnp.asarray(p.x0), jnp.asarray(game.P0_array), k, delta, phi)


def structured_step(game, args, mu):
    sw = riccati.sweep(*args, mu)
    st0 = riccati.stage0(game.problem.loop.n_x, True, sw, args[3], args[5], mu)
    d_k = -jnp.linalg.solve(st0.H_k, st0.g_k)
    return riccati.direction(game.problem.loop.n_x, True, sw, st0, d_k)


def _median_time(fn, reps):
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def newton_table(dense_Ns, structured_Ns, reps):
    mu = jnp.asarray(30.0)
    rows = {}
    for N in sorted(set(dense_Ns) | set(structured_Ns)):
        game = _game(N)
        args = _point(game)
        t_cold = time.perf_counter()
        jax.block_until_ready(structured_step(game, args, mu))
        cold = time.perf_counter() - t_cold
        s = _median_time(lambda: structured_step(game, args, mu), reps)
        d = None
        if N in dense_Ns:
            dense_newton_step(*args, mu, True)  # compile
            d = _median_time(lambda: dense_newton_step(*args, mu, True), max(1, reps // 2))
        rows[N] = (s, d, cold)
        print(f"  N = {N:5d}: structured {s * 1e3:9.1f} ms (first call {cold:6.1f} s)"
              + (f", dense {d * 1e3:10.1f} ms, ratio {d / s:8.1f}" if d else ""), flush=True)
    return rows


def block_solve_table(Ns, reps):
    """A Lanczos step: factor + solve against the solve with the factor reused (ms, ratio)."""
    for N in Ns:
        game = _game(N)
        args = _point(game)
        p = game.problem
        n_x, tau, mu = p.loop.n_x, p.horizon.tau, 30.0
        sw = riccati.sweep(*args, jnp.asarray(mu))
        b_d, b_f = jnp.ones(n_x), jnp.ones((N, p.loop.n_phi))
        fac = riccati.factor_block(n_x, sw, args[3], tau, mu, 1.5 * mu)
        fresh = lambda: riccati.solve_block(n_x, True, sw, args[3], tau, mu, 1.5 * mu, b_d, b_f)  # noqa: E731
        reused = lambda: riccati.solve_factored(n_x, True, sw, fac, b_d, b_f)  # noqa: E731
        jax.block_until_ready((fresh(), reused()))
        t_f, t_r = _median_time(fresh, 3 * reps), _median_time(reused, 3 * reps)
        print(f"  N = {N:5d}: factorised afresh {t_f * 1e3:7.2f} ms, factorisation reused "
              f"{t_r * 1e3:7.2f} ms, ratio {t_f / t_r:5.1f}", flush=True)


def _exponent(Ns, ts):
    return float(np.polyfit(np.log(Ns), np.log(ts), 1)[0])


def tune_timing():
    """(cold, from the cache, warm in-process, result): the first a fresh process with an empty
    persistent compilation cache, the second a fresh process that finds the first one's cache."""
    import tempfile

    config = ROOT / "examples/paper.toml"
    out = ROOT / "runs/bench_tune"
    times = []
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "MINMAXPID_JAX_CACHE": cache}
        for _ in range(2):
            t = time.perf_counter()
            proc = subprocess.run([sys.executable, "-m", "minmaxpid", "tune", str(config),
                                   "--out", str(out), "--force", "--no-validate"],
                                  capture_output=True, text=True, env=env)
            times.append(time.perf_counter() - t)
            if proc.returncode not in (0, 1):
                print(proc.stderr[-2000:])
    problem = load_problem(config)
    synthesize(problem)  # compile in this process
    t = time.perf_counter()
    res = synthesize(problem)
    warm = time.perf_counter() - t
    return times[0], times[1], warm, res


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes, fewer repetitions")
    ap.add_argument("--no-tune", action="store_true", help="skip the end-to-end synthesis")
    a = ap.parse_args()
    print(f"bench_synthesis: {os.cpu_count()} cores, jax {jax.__version__}, "
          f"{jax.devices()[0].platform}")
    dense_Ns = (50, 100, 200) if a.quick else (100, 200, 400)
    structured_Ns = (2000,) if a.quick else (2000, 4000)
    reps = 3 if a.quick else 5
    print("Newton iteration (median of warm calls):")
    rows = newton_table(dense_Ns, structured_Ns, reps)
    Ns_d = [N for N in rows if rows[N][1]]
    e_d = _exponent(Ns_d, [rows[N][1] for N in Ns_d])
    Ns_s = sorted(rows)
    e_s = _exponent(Ns_s, [rows[N][0] for N in Ns_s])
    N_big = max(Ns_d)
    dense_2000 = rows[N_big][1] * (2000 / N_big) ** e_d
    print(f"growth exponent in N: structured {e_s:.2f}, dense {e_d:.2f}")
    if 2000 in rows:
        print(f"N = 2000: structured {rows[2000][0] * 1e3:.1f} ms, dense (extrapolated from "
              f"N = {N_big} with exponent {e_d:.2f}) {dense_2000:.1f} s, ratio "
              f"{dense_2000 / rows[2000][0]:.0f}")
    print("Lanczos step of the wall (median of warm calls):")
    block_solve_table((500, 2000), reps)
    if not a.no_tune:
        cold, cached, warm, res = tune_timing()
        print(f"minmaxpid tune examples/paper.toml --no-validate: cold {cold:.1f} s (fresh "
              f"process, empty compilation cache), {cached:.1f} s (fresh process, the first "
              f"one's cache), warm {warm:.1f} s (the call again in-process); status {res.status}, "
              f"mu* = {res.mu:.6g}, {len(res.trials)} trials, "
              f"{sum(t.iterations for t in res.trials)} Newton iterations")


if __name__ == "__main__":
    main()
