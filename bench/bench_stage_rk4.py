"""The consistent RK4 game's stage derivatives for one Newton sweep, three ways side by side.

    python bench/bench_stage_rk4.py [N ...]        # default: 400 2000

What the sweep needs per stage: the step Jacobian A_i, ∇L_i and the contracted Hessian
λ_{i+1}ᵀ∇²x_{i+1} + ∇²L_i (examples/paper.toml, robust preset, φ ≠ 0, a fixed λ):

* adjoint — forward Jacobians and the second-order adjoint (derivatives/rk4_adjoint.py, what
  the sweep uses);
* chain — the full per-stage Hessians by the chain rule through the RK4 stages, then contracted
  (``stage_derivatives``, method "structured");
* generic — one hyper-dual lift of the whole step over all pairs of w, then contracted.

Printed per N: compile (first call) and warm time (median of 5) of each, the ratios of the warm
times to the adjoint's, and the largest difference of the contracted Hessians (round-off).
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    import minmaxpid as mmp
    from minmaxpid._jax import jax, jnp
    from minmaxpid.derivatives.rk4_adjoint import rk4_contracted_hessians, rk4_jacobians
    from minmaxpid.derivatives.stage import stage_derivatives
    from minmaxpid.discretize import rollout
    from minmaxpid.synthesis.game import Game

    sizes = [int(a) for a in (argv if argv is not None else sys.argv[1:])] or [400, 2000]
    base = mmp.load_problem(ROOT / "examples" / "paper.toml")
    print(f"cores: {len(__import__('os').sched_getaffinity(0))}")
    print("| N | method | compile + first call | warm (median of 5) | warm / adjoint | max |ΔH| |")
    print("|---|---|---|---|---|---|")
    for N in sizes:
        p = base.replace(horizon=mmp.Horizon(base.horizon.t_f * N / base.horizon.N, N))
        game = Game.from_preset(p, "robust")
        pr = game.problem
        scheme, weights, mu = pr.scheme, pr.weights, 1.5
        k, _, phi = game.zero_point()
        rng = np.random.default_rng(0)
        phi = jnp.asarray(0.1 * rng.standard_normal(phi.shape))
        lam = jnp.asarray(rng.standard_normal((N, pr.loop.n_x)))
        s = rollout(scheme, jnp.asarray(pr.x0), k, phi)

        def adjoint(s, k, phi, lam):
            _, _, _, cache = rk4_jacobians(scheme, weights, s, k, phi, mu)
            return rk4_contracted_hessians(scheme, cache, lam, mu)

        def full(method):
            def run(s, k, phi, lam):
                d = stage_derivatives(scheme, weights, s, k, phi, mu, method)
                return jnp.einsum("na,nabc->nbc", lam, d.full_zz) + d.L_zz
            return run

        rows, ref, t_ref = [], None, None
        for name, fun in (("adjoint", adjoint), ("chain", full("structured")),
                          ("generic", full("generic"))):
            f = jax.jit(fun)
            t0 = time.perf_counter()
            H = jax.block_until_ready(f(s, k, phi, lam))
            cold = time.perf_counter() - t0
            warm = []
            for _ in range(5):
                t0 = time.perf_counter()
                jax.block_until_ready(f(s, k, phi, lam))
                warm.append(time.perf_counter() - t0)
            w = statistics.median(warm)
            if ref is None:
                ref, t_ref = H, w
            diff = float(jnp.abs(H - ref).max())
            print(f"| {N} | {name} | {cold:.1f} s | {w * 1e3:.0f} ms | {w / t_ref:.1f} | "
                  f"{diff:.1e} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
