"""One Newton sweep of the robust game, this tree against another revision, side by side.

    python bench/bench_sweep.py [--against REV] [--N 500 2000] [--rounds 3]

The sweep (``riccati.sweep``: rollout, stage derivatives, costates, contracted Hessians, the
backward Riccati recursion) is most of the synthesis's time, so a change to the stage
derivatives is judged here first. REV (default HEAD) is checked out into a temporary git
worktree; each round times both trees in fresh processes, one after the other, on the same
point (examples/paper.toml, robust preset, a fixed perturbed point, μ = 1). Printed per N: the
median per-sweep time of each tree over the rounds, their ratio, and the largest difference of
J, the gradient and the stage-0 value function P between the two (round-off when the change is
a refactoring of the same arithmetic). Then, per tree, two parts: the robot node's derivatives
at the 4N RK4 stage points as the tree computes them against one hyper-dual lift of the whole
node's acceleration (M⁻¹(u − Cq̇) over its 30 direction pairs), and the maximiser's line-search merit (J and
its slope along a direction) as the tree computes it against reverse mode.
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

def median_time(f, *a):
    jax.block_until_ready(f(*a))
    ts = []
    for _ in range(7):
        t = time.perf_counter()
        jax.block_until_ready(f(*a))
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))

# The parts this tree may have: the robot node's derivatives (implicit solve against the whole
# node lifted over its 30 pairs) and the line search's merit (one JVP against reverse mode).
parts = {}
try:
    from functools import partial
    from minmaxpid.derivatives import rk4_adjoint as R
    from minmaxpid.derivatives.directions import jacobian_hessian
    loop, weights = p.scheme.loop, p.weights
    Y = jnp.asarray(rng.standard_normal((4 * N, 3 * loop.n)) * 0.3)
    node = R.robot_node(loop, weights)
    n = loop.n
    I, J = np.triu_indices(2 * n)
    Iu, Ju = np.meshgrid(np.arange(n), 2 * n + np.arange(n), indexing="ij")
    pairs = (np.concatenate([I, Iu.ravel()]), np.concatenate([J, Ju.ravel()]))
    # The acceleration lifted as a whole over its pairs, the state cost S left out: what
    # the node's derivatives were before the implicit solve (S's are written out either way).
    lifted = jax.jit(jax.vmap(lambda y: jacobian_hessian(lambda v: node(v)[:n], y,
                                                         pairs=pairs)))
    used = jax.jit(jax.vmap(lambda y: R.robot_node_derivatives(loop, weights, y)))
    parts["node: as the tree computes it"] = median_time(used, Y)
    parts["node: the whole node lifted"] = median_time(lifted, Y)
    from minmaxpid.synthesis.game import game_gradient
    try:
        from minmaxpid.synthesis.game import value_and_slope
    except ImportError:  # a tree from before it moved there
        from minmaxpid.synthesis.saddle import _value_and_slope as value_and_slope
    d_d, d_f = 0.1 * delta, 0.1 * phi

    @jax.jit
    def reverse(k, delta, phi, d_d, d_f):
        J, _, g_d, g_f = game_gradient(*args[:4], k, delta, phi, args[7])
        return J, jnp.sum(g_f * d_f) + g_d @ d_d
    merit = partial(value_and_slope, args[0], args[1], True, *args[2:4])
    parts["merit: as the tree computes it"] = median_time(merit, k, delta, phi, args[7], d_d, d_f)
    parts["merit: reverse mode"] = median_time(reverse, k, delta, phi, d_d, d_f)
except Exception as exc:  # an older tree without one of these
    parts["error"] = repr(exc)
print(json.dumps({"t": float(np.median(times)), "J": float(sw.J), "parts": parts,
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
                      f"{diff['g']:.1e}, P {diff['P']:.1e} (|P| ≤ {max(map(abs, mine[0]['P'])):.1e})",
                      flush=True)
                for tree, runs in (("this tree", mine), (a.against, theirs)):
                    parts = runs[0]["parts"]
                    if "error" in parts:
                        print(f"    {tree}: parts not timed ({parts['error'][:80]})")
                        continue
                    node = [statistics.median(r["parts"][f"node: {w}"] for r in runs)
                            for w in ("as the tree computes it", "the whole node lifted")]
                    merit = [statistics.median(r["parts"][f"merit: {w}"] for r in runs)
                             for w in ("as the tree computes it", "reverse mode")]
                    print(f"    {tree}: robot node at {4 * N} points {1e3 * node[0]:.1f} ms "
                          f"(the whole node lifted: {1e3 * node[1]:.1f} ms, {node[1] / node[0]:.2f}x); "
                          f"line-search merit {1e3 * merit[0]:.1f} ms (reverse mode: "
                          f"{1e3 * merit[1]:.1f} ms, {merit[1] / merit[0]:.2f}x)", flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(other)], cwd=ROOT,
                           check=False, capture_output=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
