"""One Newton sweep of the robust game, this tree against another revision, side by side.

    python bench/bench_sweep.py [--against REV] [--N 500 2000] [--rounds 3]

The sweep (``riccati.sweep``: rollout, stage derivatives, costates, contracted Hessians, the
backward Riccati recursion) is most of the synthesis's time, so a change to the stage
derivatives is judged here first. REV (default HEAD) is checked out into a temporary git
worktree; each round times both trees in fresh processes, one after the other, on the same
point (examples/paper.toml, robust preset, a fixed perturbed point, μ = 1). Printed per N: the
median per-sweep time of each tree over the rounds, their ratio, and the largest difference of
J, the gradient and the stage-0 value function P between the two (round-off when the change is
a refactoring of the same arithmetic).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CHILD = r"""
import json, sys, time
import numpy as np
sys.path.insert(0, sys.argv[1])
from minmaxpid import Horizon, load_problem
from minmaxpid._jax import jax, jnp
from minmaxpid.synthesis import Game, riccati
N = int(sys.argv[2])
p = load_problem(sys.argv[3])
p = p.replace(horizon=Horizon(p.horizon.t_f, N))
game = Game.from_preset(p, "robust")
p = game.problem  # the robust preset's game: the consistent RK4 scheme
rng = np.random.default_rng(0)
k = jnp.asarray(p.k0 * (1 + 0.05 * rng.standard_normal(p.loop.n_k)))
delta = jnp.asarray(0.01 * rng.standard_normal(p.loop.n_x))
phi = jnp.asarray(0.01 * rng.standard_normal((N, p.loop.n_phi)))
args = (p.scheme, p.weights, jnp.asarray(p.x0), jnp.asarray(game.P0_array), k, delta, phi,
        jnp.asarray(1.0))
sw = jax.block_until_ready(riccati.sweep(*args))
times = []
for _ in range(7):
    t = time.perf_counter()
    jax.block_until_ready(riccati.sweep(*args))
    times.append(time.perf_counter() - t)
print(json.dumps({"t": float(np.median(times)), "J": float(sw.J),
                  "g": np.concatenate([sw.g_k, sw.g_delta, sw.g_phi.ravel()]).tolist(),
                  "P": np.asarray(sw.P).ravel().tolist()}))
"""


def _time(tree: Path, N: int) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, str(tree), str(N),
                          str(ROOT / "examples" / "paper.toml")],
                         capture_output=True, text=True, check=True, cwd=tree)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", default="HEAD")
    ap.add_argument("--N", type=int, nargs="+", default=[500, 2000])
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        other = Path(tmp) / "other"
        subprocess.run(["git", "worktree", "add", "--detach", str(other), a.against], cwd=ROOT,
                       check=True, capture_output=True)
        try:
            print(f"sweep time: this tree against {a.against} (median of 7 calls per process, "
                  f"median over {a.rounds} rounds)")
            for N in a.N:
                mine, theirs = [], []
                for _ in range(a.rounds):
                    theirs.append(_time(other, N))
                    mine.append(_time(ROOT, N))
                t_m = statistics.median(r["t"] for r in mine)
                t_t = statistics.median(r["t"] for r in theirs)
                diff = {key: max(abs(x - y) for x, y in zip(
                    mine[0][key] if key != "J" else [mine[0]["J"]],
                    theirs[0][key] if key != "J" else [theirs[0]["J"]])) for key in ("J", "g", "P")}
                print(f"N = {N:5d}: this tree {1e3 * t_m:7.1f} ms, {a.against} {1e3 * t_t:7.1f} ms, "
                      f"ratio {t_t / t_m:.2f}x; max |diff| J {diff['J']:.1e}, gradient "
                      f"{diff['g']:.1e}, P {diff['P']:.1e}", flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(other)], cwd=ROOT,
                           check=False, capture_output=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
