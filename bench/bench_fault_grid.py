"""Why a threshold at φ = 0 can still move with N on the consistent game: the fault grid.

    python bench/bench_fault_grid.py [CONFIG] [--N 1000 2000] [--hold 1 2]

For each N and each hold h it prints λ_max(H_0, M), the concavity threshold at (δ, φ) = 0 of the
config's initial gains on the robust game, with the faults held over h steps (φ = Eψ, ψ one value
per h steps), computed by Lanczos (scipy ``eigsh``) on Hessian-vector products of
``game_objective`` — independent of the Riccati threshold, which it prints beside for h = 1.
Holding N = 2M faults over pairs of steps gives the N = M fault set on the N = 2M dynamics, so
the difference to the N = M value is the dynamics' error and the rest of the change with N is
the fault set's (a Ritz value over nested subspaces; docs/validation.md, "The threshold at φ = 0
and the fault grid"). Also printed: the top eigenvector's mean frequency and (ωτ)²/12, the
share that a hold of τ costs a sinusoid of that frequency.

Measured (examples/paper.toml, 5 ms filter, 2-core machine, ~3 min per line at N = 2000):
N = 1000 h = 1: 2.656931; N = 2000 h = 2: 2.654868; Riccati at N = 2000: 2.67256; 25.9 Hz.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.sparse.linalg as sla

from minmaxpid import load_problem
from minmaxpid._jax import jax, jnp
from minmaxpid.problem import Horizon
from minmaxpid.synthesis import concavity_threshold
from minmaxpid.synthesis.game import Game, game_objective


def held_threshold(game: Game, hold: int) -> tuple[float, float, int]:
    """(λ_max(H_0, M) over faults held for ``hold`` steps, the eigenvector's mean frequency in Hz,
    Hessian-vector products used)."""
    p = game.problem
    N, n_x, n_phi, tau = p.horizon.N, p.loop.n_x, p.loop.n_phi, p.horizon.tau
    if N % hold:
        raise ValueError(f"--hold {hold} must divide N = {N}")
    M = N // hold
    k, x0, P0 = jnp.asarray(p.k0), jnp.asarray(p.x0), jnp.asarray(game.P0_array)
    w_delta = np.sqrt(2.0 * np.linalg.eigvalsh(game.P0_array))  # P0 = I on the robust preset
    if not np.allclose(game.P0_array, np.eye(n_x)):
        raise ValueError("this bench whitens M = 2P0 ⊕ 2τhI for P0 = I only")

    def J(y):  # whitened coordinates: yᵀy = wᵀMw
        delta = y[:n_x] / w_delta
        psi = (y[n_x:] / np.sqrt(2.0 * tau * hold)).reshape(M, n_phi)
        return game_objective(p.scheme, p.weights, x0, P0, k, delta, jnp.repeat(psi, hold, 0), 0.0)

    grad = jax.jit(jax.grad(J))
    hvp = jax.jit(lambda v: jax.jvp(grad, (jnp.zeros(v.shape[0]),), (v,))[1])
    dim = n_x + M * n_phi
    count = [0]

    def matvec(v):
        count[0] += 1
        return np.asarray(hvp(jnp.asarray(v)))

    op = sla.LinearOperator((dim, dim), matvec=matvec, dtype=np.float64)
    vals, vecs = sla.eigsh(op, k=1, which="LA", tol=1e-9, v0=np.ones(dim))
    psi = vecs[n_x:, 0].reshape(M, n_phi)
    power = (np.abs(np.fft.rfft(psi, axis=0)) ** 2).sum(axis=1)
    freq = np.fft.rfftfreq(M, d=tau * hold)
    return float(vals[0]), float((power * freq).sum() / power.sum()), count[0]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("config", nargs="?", default="examples/paper.toml")
    parser.add_argument("--N", type=int, nargs="+", default=[1000, 2000])
    parser.add_argument("--hold", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args(argv)
    problem = load_problem(args.config)
    print(f"{'N':>6} {'hold':>4} {'λ_max (Lanczos)':>16} {'Riccati':>10} {'f (Hz)':>7} "
          f"{'(ωτ)²/12':>9} {'HVPs':>5} {'s':>6}")
    for N in args.N:
        game = Game.from_preset(problem.replace(horizon=Horizon(problem.horizon.t_f, N)), "robust")
        tau = game.problem.horizon.tau
        for hold in args.hold:
            t0 = time.perf_counter()
            lam, f, hvps = held_threshold(game, hold)
            ric = (f"{concavity_threshold(game.problem, P0=game.P0_array, rtol=1e-6):10.6f}"
                   if hold == 1 else f"{'':>10}")
            share = (2 * np.pi * f * tau * hold) ** 2 / 12
            print(f"{N:6d} {hold:4d} {lam:16.6f} {ric} {f:7.2f} {share:9.2%} {hvps:5d} "
                  f"{time.perf_counter() - t0:6.1f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
