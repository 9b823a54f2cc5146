"""Markdown cells and tables shared by every report.md writer of :mod:`minmaxpid.report`.

    fmt(value) -> str, fmt_vec(values) -> str, md_table(header, rows) -> str,
    md_matrix(m) -> str, short(text) -> str

Numbers are written the one way everywhere: None and NaN as "n/a", booleans as yes/no.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

__all__ = ["fmt", "fmt_vec", "md_matrix", "md_table", "short"]


def short(text: str, limit: int = 240) -> str:
    """A table cell: the first ``limit`` characters (the whole reason is in result.json)."""
    if len(text) <= limit:
        return text
    cut = text.rfind(" ", 0, limit)  # at a word's end, not inside a number or a word
    return text[:cut if cut > limit // 2 else limit].rstrip(" ;,") + " … (full text in result.json)"


def fmt(value: Any, spec: str = ".6g") -> str:
    """A number for a table; None/NaN as "n/a", booleans as yes/no."""
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float)):
        return format(value, spec) if math.isfinite(value) else "n/a"
    return str(value)


def fmt_vec(values: Sequence[Any] | None, spec: str = ".4g", unit: str = "") -> str:
    """A vector as "(a, b, c) unit"; None as "n/a"."""
    if values is None:
        return "n/a"
    return "(" + ", ".join(fmt(v, spec) for v in values) + ")" + (f" {unit}" if unit else "")


def md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A GitHub-flavoured Markdown table (a "|" inside a cell is escaped)."""
    cells = lambda row: "| " + " | ".join(str(c).replace("|", "\\|") for c in row) + " |"
    return "\n".join([cells(header), cells(["---"] * len(header))] + [cells(r) for r in rows])


def md_matrix(m) -> str:
    """diag(...) for a diagonal matrix, else the rows."""
    if m is None:
        return "none (no initial-state player, δ ≡ 0)"
    diagonal = all(m[i][j] == 0.0 for i in range(len(m)) for j in range(len(m)) if i != j)
    if diagonal:
        d = [m[i][i] for i in range(len(m))]
        return f"{fmt(d[0], 'g')}·I" if len(set(d)) == 1 else "diag" + fmt_vec(d, "g")
    return "[" + "; ".join(", ".join(fmt(v, "g") for v in row) for row in m) + "]"
