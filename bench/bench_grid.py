"""Grid convergence of the robust synthesis: μ*, J*, the gains and one fixed gain set's certified
threshold at several N (issue 12, item 2). The numbers a control engineer reads as properties of
the robot and its PID must not move with the grid.

    python bench/bench_grid.py RESULT_N1.json RESULT_N2.json ...      # saved `tune` results
    python bench/bench_grid.py --run 1000 2000 4000 --out runs/grid   # tune them first

Each RESULT is a `minmaxpid tune CONFIG --out DIR --N N` result.json of the same problem file.
Printed per N: μ*, J*, the gains, the reduced Hessian's eigenvalue ratio (its conditioning: a
flat valley lets the gains move without changing μ*, which is not a grid effect), then the
spreads (max − min)/min across N. "Certified threshold of fixed gains": the gains of the middle
result, at every N: the maximiser's Newton ascent at those gains and the middle μ*, then the
concavity threshold of the (δ, φ) problem at that maximiser (the nonlinear game's own
threshold, not the one at φ = 0).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def _load(path: Path) -> dict:
    r = json.loads(path.read_text())
    if r.get("gains") is None:
        raise SystemExit(f"{path}: no tuned gains (status {r.get('status')!r})")
    return r


def _k(r: dict) -> np.ndarray:
    g = r["gains"]
    return np.concatenate([g["K_P"], g["K_D"], g["K_I"]]).astype(float)


def certified_threshold(config: str, N: int, k: np.ndarray, mu: float) -> tuple[float, str]:
    """The concavity threshold of the (δ, φ) problem at the maximiser of gains k, at μ."""
    import minmaxpid as mmp
    from minmaxpid._jax import jnp
    from minmaxpid.synthesis.game import Game
    from minmaxpid.synthesis.saddle import NewtonOptions, _Game

    problem = mmp.load_problem(config)
    problem = problem.replace(horizon=mmp.Horizon(problem.horizon.t_f, N))
    game = Game.from_preset(problem, "robust")
    inner = _Game(game, mu, NewtonOptions())
    kk, d0, f0 = game.zero_point(k)
    pt = inner.inner(kk, d0, f0, tol=1e-6, max_steps=40)
    note = "maximum" if pt.failure is None else str(pt.failure)
    mu_c = mmp.concavity_threshold(game.problem, k, phi=pt.phi, delta=pt.delta, P0=game.P0,
                                   rtol=1e-6)
    return mu_c, note


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="*", type=Path, help="tune result.json files")
    ap.add_argument("--run", nargs="+", type=int, metavar="N", help="tune at these N first")
    ap.add_argument("--config", default="examples/paper.toml")
    ap.add_argument("--out", type=Path, default=Path("runs/grid"))
    args = ap.parse_args(argv)
    paths = list(args.results)
    for N in args.run or ():
        out = args.out / f"N{N}"
        t0 = time.perf_counter()
        subprocess.run(["minmaxpid", "tune", args.config, "--out", str(out), "--N", str(N),
                        "--no-validate"], check=False)
        print(f"tune at N = {N}: {time.perf_counter() - t0:.0f} s", flush=True)
        paths.append(out / "result.json")
    if len(paths) < 2:
        ap.error("give at least two results (or --run N1 N2 ...)")
    runs = sorted((_load(p) for p in paths), key=lambda r: r["problem"]["N"])
    config = runs[0]["problem"].get("config") or args.config
    mid = runs[len(runs) // 2]
    k_fixed, mu_fixed = _k(mid), float(mid["mu"])
    print(f"problem {config}, preset {mid['preset']}, scheme {mid['problem']['scheme']}, "
          f"quadrature {mid['problem']['quadrature']}")
    print("| N | status | μ* | J* | K_P | K_D | K_I | λmin/λmax (reduced Hessian) | "
          "certified threshold of the N = %d gains at μ = %.6g |" % (mid["problem"]["N"], mu_fixed))
    print("|---|---|---|---|---|---|---|---|---|")
    rows = []
    for r in runs:
        c = r["checks"] or {}
        lo, hi = c.get("min_eig_reduced_hessian"), c.get("max_abs_eig_reduced_hessian")
        cond = None if lo is None or not hi else lo / hi
        mu_c, note = certified_threshold(config, r["problem"]["N"], k_fixed, mu_fixed)
        rows.append((r["mu"], r["J"], _k(r), mu_c))
        g = r["gains"]
        fmt = lambda v: "(" + ", ".join(f"{x:.2f}" for x in v) + ")"
        print(f"| {r['problem']['N']} | {r['status']} | {r['mu']:.6g} | {r['J']:.6g} | "
              f"{fmt(g['K_P'])} | {fmt(g['K_D'])} | {fmt(g['K_I'])} | "
              f"{'n/a' if cond is None else f'{cond:.2g}'} | {mu_c:.6g} ({note}) |", flush=True)

    def spread(values):
        v = np.asarray(values, dtype=float)
        return (v.max(axis=0) - v.min(axis=0)) / np.abs(v).min(axis=0)

    mus, Js, ks, mcs = zip(*rows)
    print(f"spread across N: μ* {100 * spread(mus):.3g} %, J* {100 * spread(Js):.3g} %, "
          f"certified threshold of fixed gains {100 * spread(mcs):.3g} %, gains (largest) "
          f"{100 * spread(ks).max():.3g} % (bars: 1 %, 1 %, 0.5 %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
