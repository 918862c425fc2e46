"""Render helpers shared by the studies: the lines every report repeats and the figure axes.

Everything here reads tables (plain numbers and strings); nothing runs an experiment.
"""

from __future__ import annotations

import numpy as np


def engines_line(counts: dict[str, int]) -> str:
    """The report line naming how many experiments ran on each engine (``{engine: count}``)."""
    return ("Engines: " + ", ".join(f"{n} experiment{'s' if n > 1 else ''} on `{e}`"
                                    for e, n in sorted(counts.items()))
            + " (pinilc.sim.engines.select_engine: the compiled engine wherever it covers the "
              "scenario -- the paper's arm with any controller and setting -- else Pinocchio; "
              "both engines run the same step).")


def opening(setting: str, engines: dict[str, int]) -> list[str]:
    """A report's first lines: its setting and the engines line (:func:`engines_line`)."""
    return [setting, "", engines_line(engines), ""]


def status_text(run: dict) -> str:
    """``ok``, or ``diverged (message)``, from a run's ``status`` and ``message``."""
    if run["status"] == "ok":
        return "ok"
    return f"diverged ({run['message']})"


def pick_iterations(n: int) -> list[int]:
    """The iterations a per-iteration table shows for a run of ``n`` iterations."""
    picks = [1, 2, 3, 5, 10, 20, 25, 50, 75, 100]
    out = [i for i in picks if i <= n]
    if n not in out:
        out.append(n)
    return out


def figure(nrows=1, ncols=1, figsize=(8.0, 5.0), sharex=True):
    """A matplotlib ``Figure`` (no pyplot state) and its ``nrows x ncols`` axes array."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(nrows, ncols, sharex=sharex, squeeze=False)
    return fig, axes


def iteration_axis(ax, n):
    """Label ``ax``'s x axis as iterations 1..n (integer ticks)."""
    from matplotlib.ticker import MaxNLocator

    ax.set_xlabel("iteration")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlim(0.5, n + 0.5)


def semilog(ax, x, y, **kw):
    """``ax.semilogy`` with non-positive values left out (NaN)."""
    y = np.asarray(y, dtype=float)
    y = np.where(y > 0, y, np.nan)
    ax.semilogy(x, y, **kw)


__all__ = ["engines_line", "figure", "iteration_axis", "pick_iterations", "semilog",
           "status_text"]
