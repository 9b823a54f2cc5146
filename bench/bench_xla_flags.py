"""XLA:CPU compile options against compile time and run time, measured side by side in one run.

    python bench/bench_xla_flags.py [--quick]

Most of a short synthesis is compiling (the README's one-joint example: about 37 of its 62 s are
tracing and XLA compilation), while a long one is running compiled code (the paper's robot at
N = 2000: one Riccati sweep is 0.2–0.4 s and a synthesis runs thousands). This bench runs, each
in a fresh process (so every compilation is cold) under each set of XLA_FLAGS:

1. ``small``: the README's pendulum (N = 400), ``synthesize`` with the robust preset, wall time
   from the first import to the result;
2. ``sweep``: one structured Newton step (Riccati sweep, stage 0, direction) of the paper's robot
   at N = 2000 — the first call (compiling) and the median of warm calls.

and prints the times, the ratios to JAX's defaults, and whether μ* and J* agree bit for bit.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

FLAG_SETS = {
    "jax default": "",
    "opt level 0": "--xla_backend_optimization_level=0",
    "no fusion emitters": "--xla_cpu_use_fusion_emitters=false",
    "test suite's": ("--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true "
                     "--xla_cpu_use_fusion_emitters=false"),
}


def _small() -> dict:
    t0 = time.perf_counter()
    import jax.numpy as jnp

    import minmaxpid as mmp

    m, l, g = 1.0, 0.5, 9.81
    robot = mmp.LagrangianRobot(T=lambda q, dq: 0.5 * m * l**2 * dq[0] ** 2,
                                U=lambda q: -m * g * l * jnp.cos(q[0]), n_dof=1)
    problem = mmp.Problem(robot, mmp.Task(q0=[0.0], qd=[0.5]), mmp.Gains([20.0], [4.0], [5.0]),
                          horizon=mmp.Horizon(t_f=4.0, N=400))
    result = mmp.synthesize(problem)
    return {"wall_s": time.perf_counter() - t0, "status": str(result.status),
            "mu": float(result.mu), "J": float(result.saddle.J)}


def _sweep(reps: int) -> dict:
    sys.path.insert(0, str(ROOT / "bench"))
    from bench_synthesis import _game, _median_time, _point, structured_step

    from minmaxpid._jax import jax, jnp

    game = _game(2000)
    args = _point(game)
    mu = jnp.asarray(30.0)
    t = time.perf_counter()
    first = jax.block_until_ready(structured_step(game, args, mu))
    cold = time.perf_counter() - t
    warm = _median_time(lambda: structured_step(game, args, mu), reps)
    return {"first_s": cold, "warm_s": warm, "d_phi_0": float(first[1][0, 0])}


def _child(kind: str, reps: int) -> None:
    print(json.dumps(_small() if kind == "small" else _sweep(reps)))


def _run(kind: str, flags: str, reps: int) -> dict:
    env = {**os.environ, "XLA_FLAGS": flags}
    proc = subprocess.run([sys.executable, __file__, "--child", kind, "--reps", str(reps)],
                          capture_output=True, text=True, env=env, cwd=ROOT)
    if proc.returncode != 0:
        raise RuntimeError(f"{kind} under XLA_FLAGS={flags!r} failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer warm repetitions")
    ap.add_argument("--child", choices=("small", "sweep"), help=argparse.SUPPRESS)
    ap.add_argument("--reps", type=int, default=5, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        _child(a.child, a.reps)
        return
    reps = 3 if a.quick else 7
    print(f"bench_xla_flags: {os.cpu_count()} cores; each number from a fresh process")
    rows = {name: (_run("small", flags, reps), _run("sweep", flags, reps))
            for name, flags in FLAG_SETS.items()}
    base_small, base_sweep = rows["jax default"]
    print(f"{'XLA_FLAGS':20s} {'pendulum synthesize':>22s} {'sweep first call':>20s} "
          f"{'sweep warm':>16s}  same μ*, J*, step as default")
    for name, (small, sweep) in rows.items():
        same = (small["mu"] == base_small["mu"] and small["J"] == base_small["J"]
                and sweep["d_phi_0"] == base_sweep["d_phi_0"])
        print(f"{name:20s} {small['wall_s']:8.1f} s ({small['wall_s'] / base_small['wall_s']:4.2f}×)"
              f" {sweep['first_s']:8.1f} s ({sweep['first_s'] / base_sweep['first_s']:4.2f}×)"
              f" {sweep['warm_s'] * 1e3:7.0f} ms ({sweep['warm_s'] / base_sweep['warm_s']:4.2f}×)"
              f"  {'yes' if same else 'no'}")


if __name__ == "__main__":
    main()
