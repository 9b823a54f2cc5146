"""One worker against two: the robust tune's phases one after the other, or two at a time.

    python bench/bench_workers.py [--N 2000] [--config examples/paper.toml]

Runs ``minmaxpid tune CONFIG --N N --no-validate`` twice in fresh processes, one after the
other (the two-worker run needs both cores, so the pair cannot run side by side): with
``[solver] workers = 1`` (everything in one process) and ``workers = 2`` (the μ* search beside
the bisection, then the curve's lower chain beside its upper one, each in a child pinned to a
core of its own; minmaxpid.synthesis.pipeline). Both reuse
the persistent compilation cache, which a first, unmeasured run fills. Prints each run's wall
time and phase times (from result.json), the ratio, and whether μ*, μ_u and the curve's J*
agree (bit for bit on the same machine: tests/test_background.py checks it on a small
problem). Needs two usable cores.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _config(source: Path, workers: int, folder: Path) -> Path:
    text = source.read_text()
    if re.search(r"^\s*workers\s*=", text, re.M):
        text = re.sub(r"^\s*workers\s*=.*$", f"workers = {workers}", text, flags=re.M)
    elif "[solver]" in text:
        text = text.replace("[solver]", f"[solver]\nworkers = {workers}", 1)
    else:
        text += f"\n[solver]\nworkers = {workers}\n"
    path = folder / f"workers{workers}.toml"
    path.write_text(text)
    # Relative paths of the problem file ([evaluation] scenarios, urdf) stay valid.
    for name in os.listdir(source.parent):
        target = folder / name
        if not target.exists() and name != source.name:
            target.symlink_to(source.parent / name)
    return path


def _tune(config: Path, N: int, out: Path) -> tuple[float, dict]:
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "minmaxpid", "tune", str(config), "--N", str(N),
                    "--no-validate", "--out", str(out)], check=False, cwd=ROOT,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t, json.loads((out / "result.json").read_text())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, default=2000)
    ap.add_argument("--config", type=Path, default=ROOT / "examples/paper.toml")
    args = ap.parse_args()
    cores = len(os.sched_getaffinity(0))
    print(f"{cores} usable cores; {args.config.name}, N = {args.N}")
    if cores < 2:
        print("two workers need two usable cores")
        return 1
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        configs = {w: _config(args.config.resolve(), w, folder) for w in (1, 2)}
        _tune(configs[2], args.N, folder / "fill")  # fills the compilation cache
        rows = {w: _tune(configs[w], args.N, folder / f"out{w}") for w in (1, 2)}
    for w, (seconds, r) in rows.items():
        curve = r.get("curve") or {}
        print(f"workers = {w}: {seconds:7.1f} s  status {r['status']}, μ_u = {r['mu']}, "
              f"μ* = {(r.get('mu_star') or {}).get('mu')}, curve in "
              f"{curve.get('computed_in')!r}, {len(curve.get('points', []))} points")
    (t1, r1), (t2, r2) = rows[1], rows[2]
    J1 = [p["J"] for p in (r1.get("curve") or {}).get("points", [])]
    J2 = [p["J"] for p in (r2.get("curve") or {}).get("points", [])]
    worst = max((abs(a - b) / abs(a) for a, b in zip(J1, J2)), default=float("nan"))
    print(f"ratio one/two workers: {t1 / t2:.2f}; μ_u equal: {r1['mu'] == r2['mu']}; curve J* "
          f"largest relative difference {worst:.2e} over {min(len(J1), len(J2))} points")
    return 0


if __name__ == "__main__":
    sys.exit(main())
