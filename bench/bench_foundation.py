"""Foundation benchmark: one forward simulation and one full set of stage derivatives at N = 2000.

Measured side by side in one run on the paper's experiment (examples/paper.toml):
  * forward simulation (AB4, N steps): cold (first call, includes compilation) and warm;
  * all stage derivatives (eq. 72): hyper-dual numbers (the product's method; structured —
    the robot lifted over (q̂, q̇, u) only — and generic — all pairs of (x, k, φ)) vs JAX
    autodiff (jax.jacfwd / jax.hessian vmapped over the stages), same outputs, and the ratios;
  * the robot node g(y) = (M⁻¹(u − Cq̇), S) at 4N points (the RK4 game's nonlinear part): hyper-dual
    over every pair of y = (q̂, q̇, u), over the pairs on which it can curve (the product's), and
    jax.jacfwd twice;
  * the reverse-mode gradient of J, for scale.

Usage:  python bench/bench_foundation.py [--N 2000] [--config examples/paper.toml] [--repeat 10]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from pathlib import Path

import numpy as np

from minmaxpid._jax import jax, jnp
from minmaxpid.config import load_problem
from minmaxpid.derivatives.directions import jacobian_hessian
from minmaxpid.derivatives.rk4_adjoint import robot_node, robot_node_derivatives
from minmaxpid.derivatives.stage import stage_derivatives, step_jacobians
from minmaxpid.discretize import rollout
from minmaxpid.objective import objective_and_gradient, stage_cost


def timed(fn, repeat):
    t0 = time.perf_counter()
    jax.block_until_ready(fn())
    cold = time.perf_counter() - t0
    warm = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        warm.append(time.perf_counter() - t0)
    return cold, statistics.median(warm)


def autodiff_stage_derivatives(scheme, weights, s, k, phi, mu):
    """The same local derivatives as ``stage_derivatives`` by JAX autodiff (the comparison)."""
    loop = scheme.loop
    n_x, n_k = loop.n_x, loop.n_k

    def local(z):
        xi, ki, pi = z[:n_x], z[n_x:n_x + n_k], z[n_x + n_k:]
        cost = scheme.tau * stage_cost(loop, weights, xi, ki, pi, mu)
        return jnp.concatenate([loop.rhs(xi, ki, pi), cost[None]])

    N = phi.shape[0]
    z = jnp.concatenate([scheme.state(s[:N]), jnp.broadcast_to(k, (N, n_k)), phi], axis=1)
    one = lambda zi: (local(zi), jax.jacfwd(local)(zi), jax.hessian(local)(zi))  # noqa: E731
    if loop.n <= 3:
        return jax.vmap(one)(z)
    # Beyond 3 joints, vmapping jax.hessian through the rigid-body algorithms over all N stages
    # needs ~30 GB (6 joints): map in batches instead.
    return jax.lax.map(one, z, batch_size=100)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(Path(__file__).parent.parent / "examples/paper.toml"))
    ap.add_argument("--N", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=10)
    args = ap.parse_args()

    problem = load_problem(args.config)
    problem = problem.replace(horizon=type(problem.horizon)(problem.horizon.t_f, args.N))
    scheme, weights = problem.scheme, problem.weights
    x0, k = jnp.asarray(problem.x0), jnp.asarray(problem.k0)
    rng = np.random.default_rng(0)
    phi = jnp.asarray(1e-3 * rng.standard_normal((args.N, problem.loop.n_phi)))
    mu = 10.0
    rows = []
    rows.append(("forward simulation (rollout)",) + timed(lambda: rollout(scheme, x0, k, phi), args.repeat))
    s = rollout(scheme, x0, k, phi)
    hd = jax.jit(lambda s, k, phi: stage_derivatives(scheme, weights, s, k, phi, mu))
    rows.append(("stage derivatives, hyper-dual structured",) + timed(lambda: hd(s, k, phi), args.repeat))
    # The generic lifting carries every pair of the n_z = 16n inputs: beyond 3 joints it needs
    # tens of GB at N = 2000 (66 GB for 6), and the product never uses it.
    generic = problem.n <= 3
    if generic:
        hdg = jax.jit(lambda s, k, phi: stage_derivatives(scheme, weights, s, k, phi, mu,
                                                          "generic"))
        rows.append(("stage derivatives, hyper-dual generic",)
                    + timed(lambda: hdg(s, k, phi), args.repeat))
    else:
        rows.append(("stage derivatives, hyper-dual generic (skipped, n > 3)", math.nan, math.nan))
    ad = jax.jit(lambda s, k, phi: autodiff_stage_derivatives(scheme, weights, s, k, phi, mu))
    rows.append(("stage derivatives, jax.jacfwd/hessian",) + timed(lambda: ad(s, k, phi), args.repeat))
    d = hd(s, k, phi)
    jac = jax.jit(lambda d: step_jacobians(scheme, d))
    rows.append(("step Jacobians assembled (AB4 structure)",) + timed(lambda: jac(d), args.repeat))
    grad = lambda: objective_and_gradient(scheme, weights, x0, k, phi, mu)
    rows.append(("objective + reverse-mode gradient",) + timed(grad, args.repeat))
    loop, n = problem.loop, problem.n
    qs = np.concatenate([np.asarray(s[:, :2 * n])] * 4)[:4 * args.N]  # (q̂, q̇) along the run
    Y = jnp.asarray(np.concatenate([qs, 10.0 * rng.standard_normal((qs.shape[0], n))], axis=1))
    node = robot_node(loop, weights)
    node_all = jax.jit(jax.vmap(lambda y: jacobian_hessian(node, y)))
    node_pairs = jax.jit(jax.vmap(lambda y: robot_node_derivatives(loop, weights, y)))
    node_ad = jax.jit(jax.vmap(lambda y: (node(y), jax.jacfwd(node)(y),
                                          jax.jacfwd(jax.jacfwd(node))(y))))
    node_rows = [(f"robot node x {4 * args.N}, hyper-dual all {3 * n * (3 * n + 1) // 2} pairs",)
                 + timed(lambda: node_all(Y), args.repeat),
                 ("robot node, hyper-dual where it curves (product)",)
                 + timed(lambda: node_pairs(Y), args.repeat),
                 ("robot node, jax.jacfwd(jax.jacfwd)",) + timed(lambda: node_ad(Y), args.repeat)]
    node_err = float(jnp.abs(node_pairs(Y)[2] - node_ad(Y)[2]).max() / jnp.abs(node_ad(Y)[2]).max())
    rows += node_rows

    # Agreement of the two derivative methods (they must be the same numbers).
    f_ad, J_ad, H_ad = ad(s, k, phi)
    n_x = problem.loop.n_x
    err = max(float(jnp.abs(d.f_zz - H_ad[:, :n_x]).max() / jnp.abs(H_ad[:, :n_x]).max()),
              float(jnp.abs(d.L_zz - H_ad[:, n_x]).max() / jnp.abs(H_ad[:, n_x]).max()))

    n_z = d.f_z.shape[-1]
    print(f"# {problem.robot.name}, n = {problem.n}, N = {args.N}, z = (x, k, φ) of size {n_z}, "
          f"{n_z * (n_z + 1) // 2} hyper-dual direction pairs per stage; "
          f"{jax.devices()[0].platform}, median of {args.repeat}")
    print("cold = first call in this process (compilation included); warm = median afterwards")
    print(f"{'what':50s} {'cold s':>9s} {'warm s':>9s}")
    for name, cold, warm in rows:
        print(f"{name:50s} {cold:9.3f} {warm:9.4f}")
    print(f"ratio hyper-dual structured / autodiff (warm): {rows[1][2] / rows[3][2]:.2f}")
    print(f"ratio hyper-dual generic / autodiff (warm):    {rows[2][2] / rows[3][2]:.2f}")
    print(f"max relative difference hyper-dual vs autodiff Hessians: {err:.2e}")
    print(f"robot node, ratio all pairs / where it curves (warm): "
          f"{node_rows[0][2] / node_rows[1][2]:.2f}; where it curves / jax.jacfwd²: "
          f"{node_rows[1][2] / node_rows[2][2]:.2f}; max relative difference {node_err:.2e}")


if __name__ == "__main__":
    main()
