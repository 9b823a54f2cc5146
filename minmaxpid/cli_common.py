"""The helpers every ``minmaxpid`` command shares (:mod:`minmaxpid.cli` and its ``cli_*`` modules).

What lives here: the version string, the progress line on stderr, the formatting of gain vectors
and eigenvalues, the --N/--t-f/--no-stability-check and --out/--force flags with their checks,
the stability check that --no-stability-check turns into a warning, the preset names and the
paper's problem file. The command modules (:mod:`minmaxpid.cli_simulate`, ``cli_tune``,
``cli_evaluate``, ``cli_validate``, ``cli_list``) and the parser (:mod:`minmaxpid.cli`) import
from here; this module imports none of them, so the command line has no import circle. Heavy
modules (JAX, matplotlib) are imported only inside the functions that need them: ``--help``
stays instant.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from .report.progress import PROG

__all__ = ["PAPER_CONFIG", "PRESETS", "check_out", "out_flags", "paper_config",
           "stability_checked"]

PRESETS = ("robust", "paper")  # = minmaxpid.synthesis.PRESETS, without importing JAX for --help
PAPER_CONFIG = "paper.toml"


def _version() -> str:
    package = sys.modules.get("minmaxpid")
    if getattr(package, "__version__", None):
        return str(package.__version__)
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("minmaxpid")
    except PackageNotFoundError:
        return "unknown"


def _progress(message: str) -> None:
    print(f"{PROG}: {message}", file=sys.stderr, flush=True)


def _eigen_list(lams) -> list[dict[str, float]]:
    """Eigenvalues sorted slowest first (largest real part), as {re, im} (1/s)."""
    return [{"re": float(l.real), "im": float(l.imag)}
            for l in sorted(np.asarray(lams), key=lambda l: (-l.real, -abs(l.imag)))]


def _fmt_vec(values, units: Sequence[str] | None = None, spec: str = ".4g") -> str:
    parts = []
    for j, v in enumerate(values):
        text = "n/a" if v is None or not math.isfinite(v) else format(v, spec)
        parts.append(f"{text} {units[j]}" if units and v is not None else text)
    return "(" + ", ".join(parts) + ")"


def _apply_horizon_overrides(problem, args):
    """A copy of ``problem`` with --N/--t-f applied (validated, errors naming the flag)."""
    from .problem import Horizon

    if args.N is None and args.t_f is None:
        return problem
    flags = " ".join(f for f in (f"--N {args.N}" if args.N is not None else "",
                                 f"--t-f {args.t_f}" if args.t_f is not None else "") if f)
    try:
        horizon = Horizon(t_f=problem.horizon.t_f if args.t_f is None else args.t_f,
                          N=problem.horizon.N if args.N is None else args.N)
        return problem.replace(horizon=horizon)
    except (ValueError, TypeError) as err:
        raise ValueError(f"{flags}: {err}") from None


def paper_config() -> Path:
    """examples/paper.toml of the source tree when run from it, else the package's copy."""
    repo = Path(__file__).resolve().parents[1] / "examples" / PAPER_CONFIG
    return repo if repo.is_file() else Path(__file__).resolve().parent / "data" / PAPER_CONFIG


def out_flags(parser: argparse.ArgumentParser) -> None:
    """--out DIR and --force (write into a folder that already holds files)."""
    parser.add_argument("--out", metavar="DIR", required=True,
                        help="output folder (created; refused if it holds files, unless --force)")
    parser.add_argument("--force", action="store_true",
                        help="write into --out even if it holds files (same names are replaced)")


def check_out(args: argparse.Namespace) -> None:
    """Refuse an --out folder that holds files unless --force: runs must not mix silently."""
    out = getattr(args, "out", None)
    if out is None:
        return
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {out}: exists and is not a directory")
    if out.is_dir() and not getattr(args, "force", False):
        names = sorted(p.name + ("/" if p.is_dir() else "") for p in out.iterdir())
        if names:
            shown = ", ".join(names[:4]) + (f", … ({len(names)} entries)" if len(names) > 4 else "")
            raise ValueError(f"--out {out}: the folder is not empty ({shown}), and this run's "
                             f"files would mix with an earlier run's; choose a new folder, or "
                             f"pass --force to write into it (files of the same name are "
                             f"replaced)")


def _horizon_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--N", metavar="N", type=int, default=None,
                        help="number of steps, overrides [horizon] N")
    parser.add_argument("--t-f", metavar="T", dest="t_f", type=float, default=None,
                        help="final time in s, overrides [horizon] t_f")
    parser.add_argument("--no-stability-check", dest="no_stability_check", action="store_true",
                        help="go on when the loop linearised at the initial state or the "
                             "set-point is unstable (a warning is printed)")


def stability_checked(check, args: argparse.Namespace, where: str):
    """``check()`` (a stability check); with --no-stability-check its UnstableStepError becomes
    a warning on stderr and None is returned."""
    from .discretize import UnstableStepError

    try:
        return check()
    except UnstableStepError as err:
        if not getattr(args, "no_stability_check", False):
            raise type(err)(f"{where}: {err}") from None
        _progress(f"warning: --no-stability-check: going on although {where}: {err}")
        return None
