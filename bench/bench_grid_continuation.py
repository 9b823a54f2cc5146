"""Grid continuation against one grid (issue 13, item 5), measured side by side in one run.

    python bench/bench_grid_continuation.py [CONFIG] [--N N] [--out DIR]

Runs ``minmaxpid tune CONFIG --no-validate`` twice at the same time, each in a fresh process
with its own empty compilation cache and pinned to its own core (one XLA thread each, so that
neither steals the other's core): once with ``[solver] coarse_N = 0`` (every search on the
problem's grid) and once with the file's own setting (by default "auto": the searches on the
coarse grid of minmaxpid.synthesis.grid). Prints per run the wall time, the time of each phase
(from the progress log's time stamps), the μ_c evaluations per grid, the bisection's trials,
μ*, μ_u, J*, and the ratios. On a machine with one core the runs go one after the other.

Default CONFIG: examples/paper.toml (N = 2000, curve off). It takes about as long as the slower
run: tens of minutes at N = 2000 on the project's 2-core machine.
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
PHASES = (("compile + initial threshold", "descending the concavity threshold"),
          ("threshold descent", "the fault-free optimum"),
          ("fault-free optimum", "smallest certifiable"),
          ("μ* search", "μ* = "),
          ("bisection", "synthesis: "))
STAMP = re.compile(r"^minmaxpid:(?: \[\w+\])?\s+([0-9.]+) s  (.*)$")


def _variant(config: Path, folder: Path, coarse_N) -> Path:
    text = config.read_text()
    if coarse_N is not None:
        text = re.sub(r"(?m)^coarse_N\s*=.*\n", "", text)
        text = re.sub(r"(?m)^\[solver\]\s*\n", f"[solver]\ncoarse_N = {coarse_N}\n", text, count=1)
        if f"coarse_N = {coarse_N}" not in text:
            text += f"\n[solver]\ncoarse_N = {coarse_N}\n"
    path = folder / f"{config.stem}_{'own' if coarse_N is None else coarse_N}.toml"
    path.write_text(text)
    return path


def _start(name: str, config: Path, folder: Path, N, core: int | None):
    env = {**os.environ, "MINMAXPID_JAX_CACHE": str(folder / f"cache_{name}"),
           "XLA_FLAGS": (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false"
                         " intra_op_parallelism_threads=1").strip()}
    cmd = [sys.executable, "-m", "minmaxpid", "tune", str(config), "--out",
           str(folder / name), "--no-validate"] + ([] if N is None else ["--N", str(N)])
    preexec = (lambda: os.sched_setaffinity(0, {core})) if core is not None else None
    log = open(folder / f"{name}.log", "w")
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env,
                            preexec_fn=preexec, cwd=config.parent), time.perf_counter()


def _phases(log: str) -> dict[str, float]:
    stamps = [(float(m.group(1)), m.group(2)) for m in map(STAMP.match, log.splitlines()) if m]
    out, last = {}, 0.0
    for name, marker in PHASES:
        t = next((t for t, text in stamps if text.lstrip().startswith(marker)), None)
        if t is not None:
            out[name] = t - last
            last = t
    return out


def _summary(folder: Path, name: str, wall: float) -> dict:
    log = (folder / f"{name}.log").read_text()
    rec = json.loads((folder / name / "robust" / "result.json").read_text()) \
        if (folder / name / "robust").exists() else json.loads((folder / name / "result.json")
                                                              .read_text())
    trials = rec["bisection"]
    coarse = rec["initial"].get("coarse_grid") or {}
    return {"wall": wall, "phases": _phases(log), "mu_star": rec["mu_star"]["mu"],
            "mu_star_status": rec["mu_star"]["status"], "mu_u": rec["mu"], "J": rec["J"],
            "status": rec["status"], "coarse_N": coarse.get("N"),
            "mu_c_evaluations": (coarse.get("smallest_mu", {}).get("evaluations"),
                                 rec["mu_star"].get("evaluations")),
            "trials": (len(trials), sum(t["newton_iterations"] for t in trials)),
            "gains": rec["gains"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config", nargs="?", default=str(ROOT / "examples/paper.toml"))
    ap.add_argument("--N", type=int, default=None)
    ap.add_argument("--out", default=None, help="folder for the runs (default: a temporary one)")
    args = ap.parse_args(argv)
    config = Path(args.config).resolve()
    folder = Path(args.out or tempfile.mkdtemp(prefix="bench_grid_")).resolve()
    folder.mkdir(parents=True, exist_ok=True)
    cores = sorted(os.sched_getaffinity(0))
    print(f"{config.name}, N = {args.N or 'as in the file'}; cores available: {len(cores)}; "
          f"runs in {folder}")
    runs = {"one grid": _variant(config, folder, 0), "coarse grid": _variant(config, folder, None)}
    started, results = {}, {}
    parallel = len(cores) >= 2
    for i, (name, path) in enumerate(runs.items()):
        key = name.replace(" ", "_")
        started[name] = _start(key, path, folder, args.N, cores[i] if parallel else None)
        if not parallel:
            proc, t0 = started[name]
            proc.wait()
            results[name] = time.perf_counter() - t0
    for name, (proc, t0) in started.items():
        if name not in results:
            proc.wait()
            results[name] = time.perf_counter() - t0
    summaries = {}
    for name, (proc, _) in started.items():
        if proc.returncode not in (0, 1):
            print(f"{name}: exit {proc.returncode}; see {folder / (name.replace(' ', '_') + '.log')}")
            return 1
        summaries[name] = _summary(folder, name.replace(" ", "_"), results[name])
    names = list(summaries)
    print(f"\n{'':28s}" + "".join(f"{n:>16s}" for n in names) + f"{'ratio':>10s}")
    rows = [("wall time (s)", lambda s: s["wall"])] + [
        (f"  {phase} (s)", lambda s, p=phase: s["phases"].get(p, float("nan"))) for phase, _ in PHASES]
    for label, get in rows:
        a, b = (get(summaries[n]) for n in names)
        print(f"{label:28s}{a:16.1f}{b:16.1f}{a / b if b else float('nan'):10.2f}")
    for label, key, fmt in (("μ*", "mu_star", ".6g"), ("μ_u", "mu_u", ".6g"), ("J*", "J", ".6g")):
        print(f"{label:28s}" + "".join(f"{format(summaries[n][key], fmt):>16s}" for n in names))
    for n in names:
        s = summaries[n]
        print(f"\n{n}: status {s['status']}; μ* {s['mu_star_status']}; coarse grid N = "
              f"{s['coarse_N']}; μ_c evaluations (coarse, problem grid) = {s['mu_c_evaluations']}; "
              f"bisection (on the problem's grid): {s['trials'][0]} trials, {s['trials'][1]} "
              "Newton iterations")
        print(f"  gains: {s['gains']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
