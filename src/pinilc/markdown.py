"""Markdown helpers shared by the studies and REPORT.md: number formatting, cells, tables.

Renderers build their text from these only, so that every table escapes ``|`` the same way
and every number is printed with the same rule.
"""

from __future__ import annotations

import math
import os
import platform

#: what a missing or non-finite number prints as
MISSING = "—"


def fmt(x, digits: int = 3) -> str:
    """``x`` with ``digits`` significant digits (``%g``); strings pass through, ``None`` and
    non-finite numbers print as :data:`MISSING`."""
    if x is None:
        return MISSING
    if isinstance(x, str):
        return x
    x = float(x)
    if not math.isfinite(x):
        return MISSING
    return f"{x:.{digits}g}"


def cell(x) -> str:
    """One table cell: ``str(x)`` with ``|`` escaped."""
    return str(x).replace("|", "\\|")


def table(header, rows) -> str:
    """A markdown table (header, separator, one line per row); ``|`` inside cells is escaped."""
    out = ["| " + " | ".join(cell(h) for h in header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(cell(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def verdict(ok: bool) -> str:
    """The bold verdict of a rule: holds / does not hold."""
    return "**holds**" if ok else "**does not hold**"


def machine() -> str:
    """The machine line of a generated report (architecture, cores, Python)."""
    return f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


__all__ = ["MISSING", "cell", "fmt", "machine", "table", "verdict"]
