"""The paper's figures: Figs. 3 and 4 (errors over time), Fig. 5 (maximum errors per
iteration), Figs. 6 and 7 (the screw's error for several Lambdas).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from pinilc.errors import InvalidParameterError
from pinilc.output.plots.style import (
    _QUANTITIES,
    JOINT_NAMES,
    OVERLAY_STYLES,
    _check_experiments,
    _check_quantity,
    _coordinate,
    _iteration_colours,
    _iteration_key,
    _require_trials,
    _subtitle,
    _symbol,
    _trial_label,
    joint_units,
)

__all__ = ["COINCIDE_RTOL", "max_errors", "position_errors", "screw_errors", "velocity_errors"]

#: Two curves whose largest difference is below this fraction of their peak are said to
#: coincide (a note under the axes names them).
COINCIDE_RTOL = 0.02
_MARKS_PER_CURVE = 12


# --------------------------------------------------------------------------- Figs. 3 and 4
def _time_series(experiment, quantity: str, title: str, figsize) -> Figure:
    _check_quantity(quantity)
    trials = _require_trials(experiment, "to draw its errors over time")
    units = joint_units(_coordinate(experiment), quantity)
    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(3, 1, sharex=True, squeeze=False)[:, 0]
    colours = _iteration_colours(len(trials))
    for trial, colour in zip(trials, colours, strict=True):
        t = np.asarray(trial.t, dtype=float)
        y = np.asarray(getattr(trial, quantity), dtype=float)
        k = min(len(t), len(y))
        for j, ax in enumerate(axes):
            ax.plot(t[:k], y[:k, j], color=colour, lw=1.0, label=_trial_label(trial))
    for j, ax in enumerate(axes):
        ax.set_ylabel(f"{_symbol(quantity, j + 1)} [{units[j]}]")
        ax.set_title(JOINT_NAMES[j], fontsize="medium", loc="left")
        ax.grid(True, alpha=0.3)
        ax.axhline(0.0, color="0.5", lw=0.5)
    axes[-1].set_xlabel("t [s]")
    _iteration_key(fig, axes, trials)
    fig.suptitle(f"{title}\n{_subtitle(experiment)}", fontsize="medium")
    return fig


def position_errors(experiment, *, figsize=(8.0, 7.5)) -> Figure:
    """Paper Fig. 3: position error e_j(t) = q_dj(t) - q_j(t) of every joint, per iteration.

    Parameters
    ----------
    experiment : Experiment
        Its trials' ``t`` [s] and ``e`` (K, 3) are drawn: three stacked axes (one per joint),
        one curve per iteration.
    figsize : tuple of float
        Figure size [in].

    Returns
    -------
    matplotlib.figure.Figure
    """
    return _time_series(experiment, "e", "Fig. 3 of the paper: position error of every joint "
                        "after each iteration", figsize)


def velocity_errors(experiment, *, figsize=(8.0, 7.5)) -> Figure:
    """Paper Fig. 4: velocity error e'_j(t) = q_dj'(t) - q_j'(t) of every joint, per iteration.

    Parameters
    ----------
    experiment : Experiment
        Its trials' ``t`` [s] and ``edot`` (K, 3) are drawn: three stacked axes, one curve per
        iteration.
    figsize : tuple of float
        Figure size [in].

    Returns
    -------
    matplotlib.figure.Figure
    """
    return _time_series(experiment, "edot", "Fig. 4 of the paper: velocity error of every joint "
                        "after each iteration", figsize)


# --------------------------------------------------------------------------- Fig. 5
def max_errors(experiment, *, figsize=(8.0, 6.5)) -> Figure:
    """Paper Fig. 5: max_t |e_j| and max_t |e'_j| per joint over the iterations (log scale).

    The metrics are the full-rate ones of the trials (``max_abs_e``, ``max_abs_edot``).

    Parameters
    ----------
    experiment : Experiment
        Two stacked axes: max |e| (top) and max |e'| (bottom), one curve per joint.
    figsize : tuple of float
        Figure size [in].

    Returns
    -------
    matplotlib.figure.Figure
    """
    trials = _require_trials(experiment, "to draw its maximum errors")
    coordinate = _coordinate(experiment)
    its = np.array([tr.iteration for tr in trials])
    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(2, 1, sharex=True, squeeze=False)[:, 0]
    for ax, quantity, metric in zip(axes, _QUANTITIES, ("max_abs_e", "max_abs_edot"),
                                    strict=True):
        units = joint_units(coordinate, quantity)
        values = np.array([np.asarray(getattr(tr, metric), dtype=float) for tr in trials])
        for j in range(3):
            ax.plot(its, values[:, j], marker="o", lw=1.2,
                    label=f"{JOINT_NAMES[j]} [{units[j]}]")
        sym = "|e_j|" if quantity == "e" else "|\\dot e_j|"
        unit_text = (units[1] if coordinate == "screw_angle"
                     else f"{units[0].split()[0]} (joint 1), {units[1]}")
        ax.set_ylabel(f"max$_t$ ${sym}$ [{unit_text}]")
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize="small")
    axes[-1].set_xlabel("iteration")
    axes[-1].xaxis.set_major_locator(MaxNLocator(integer=True))
    fig.suptitle("Fig. 5 of the paper: maximum absolute position and velocity error per "
                 f"iteration\n{_subtitle(experiment)}", fontsize="medium")
    return fig


# --------------------------------------------------------------------------- Figs. 6 and 7
def _pick_trial(experiment, iteration: int):
    trials = _require_trials(experiment, "to pick an iteration")
    if not isinstance(iteration, (int, np.integer)) or isinstance(iteration, bool):
        raise InvalidParameterError("iteration", iteration,
                                    "an integer: a 1-based iteration number, or negative to "
                                    "count from the end (-1 = final)")
    if iteration < 0:
        if -iteration > len(trials):
            raise InvalidParameterError("iteration", iteration,
                                        f"-1..-{len(trials)} (the experiment holds "
                                        f"{len(trials)} trials)")
        return trials[iteration]
    for tr in trials:
        if tr.iteration == iteration:
            return tr
    raise InvalidParameterError("iteration", iteration, "one of the iterations held: "
                                + ", ".join(str(tr.iteration) for tr in trials))


def _lambda_values(experiment):
    lambdas = getattr(experiment.scenario, "lambdas", None)
    if lambdas is None or _coordinate(experiment) == "direct":
        return None
    return lambdas()


def _lambda_text(experiment, label: str = "") -> str:
    """`` (Lambda_u = ..., Lambda_d = ...)``, or "" when ``label`` already shows both values."""
    values = _lambda_values(experiment)
    if values is None:
        return ""
    up, down = (f"{x:.4g}" for x in values)
    if up in label and down in label:
        return ""  # the label quotes them already: no repeated numbers
    return f" ($\\Lambda_u$ = {up}, $\\Lambda_d$ = {down})"


def _coincidence(t_a, y_a, t_b, y_b) -> float | None:
    """max|y_a - y_b| / max(|y_a|, |y_b|) when both are sampled on the same times, else None."""
    if t_a.shape != t_b.shape or not np.array_equal(t_a, t_b):
        return None
    peak = max(np.nanmax(np.abs(y_a), initial=0.0), np.nanmax(np.abs(y_b), initial=0.0))
    if not np.isfinite(peak):
        return None
    if peak == 0.0:
        return 0.0
    return float(np.nanmax(np.abs(y_a - y_b)) / peak)


def screw_errors(experiments, quantity: str = "edot", iteration: int = -1, *,
                 figsize=(8.0, 4.5)) -> Figure:
    """Paper Figs. 6 and 7: the screw's (joint 1) velocity or position error for several Lambdas.

    Fig. 6 is ``quantity="edot"`` (velocity error of the screw), Fig. 7 ``quantity="e"``
    (angular error of the screw), both "after the fifth iteration" (§III.C), i.e. the final
    iteration by default. Each curve has its own colour, line style and marker
    (:data:`OVERLAY_STYLES`), so that curves lying on top of each other stay visible; pairs
    that differ by less than :data:`COINCIDE_RTOL` of their peak are named in a note under the
    axes.

    Parameters
    ----------
    experiments : dict
        ``{label: Experiment}``, e.g. ``{"f = 0.15": exp_a, "f = 0.19": exp_b}``; one curve per
        label (the Lambdas of the scenario are appended to it unless the label shows them
        already). All must share the joint-1 coordinate.
    quantity : {"edot", "e"}
        Velocity error (Fig. 6) or position error (Fig. 7).
    iteration : int
        1-based iteration number, or negative to count from the end (-1: the last trial held).
    figsize : tuple of float
        Figure size [in].

    Returns
    -------
    matplotlib.figure.Figure
    """
    _check_quantity(quantity)
    experiments = _check_experiments(experiments, "one curve per Lambda set")
    coordinates = {_coordinate(exp) for exp in experiments.values()}
    if len(coordinates) > 1:
        raise InvalidParameterError("experiments", f"coordinates {sorted(coordinates)}",
                                    "experiments sharing one joint-1 coordinate (their joint-1 "
                                    "errors have different units)")
    coordinate = coordinates.pop()
    unit = joint_units(coordinate, quantity)[0]
    fig = Figure(figsize=figsize, layout="constrained")
    ax = fig.subplots()
    its = set()
    curves = []
    colours = _iteration_colours(max(len(experiments), 1))
    for k, (label, exp) in enumerate(experiments.items()):
        trial = _pick_trial(exp, iteration)
        its.add(trial.iteration)
        t = np.asarray(trial.t, dtype=float)
        y = np.asarray(getattr(trial, quantity), dtype=float)
        n = min(len(t), len(y))
        t, y = t[:n], y[:n, 0]
        status = "" if trial.status == "ok" else f" ({trial.status})"
        linestyle, width, marker = OVERLAY_STYLES[k % len(OVERLAY_STYLES)]
        step = max(1, n // _MARKS_PER_CURVE)
        ax.plot(t, y, color=colours[k], linestyle=linestyle, lw=width, marker=marker,
                markersize=4.5, markevery=(min(n - 1, (k * step) // 4), step) if n else None,
                markerfacecolor="none" if marker else None,
                label=f"{label}{_lambda_text(exp, label)}{status}")
        curves.append((label, t, y))
    notes = []
    for a in range(len(curves)):
        for b in range(a + 1, len(curves)):
            rel = _coincidence(curves[a][1], curves[a][2], curves[b][1], curves[b][2])
            if rel is not None and rel < COINCIDE_RTOL:
                notes.append(f"'{curves[b][0]}' lies on '{curves[a][0]}' (largest difference "
                             f"{100 * rel:.2g} % of the peak)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{_symbol(quantity, 1)} [{unit}]")
    ax.grid(True, alpha=0.3)
    ax.axhline(0.0, color="0.5", lw=0.5)
    fig.legend(loc="outside lower center", fontsize="small",
               ncols=2 if len(curves) > 1 else 1)
    if notes:
        ax.annotate("\n".join(notes), xy=(0.0, 1.0), xycoords="axes fraction",
                    xytext=(4, -4), textcoords="offset points", ha="left", va="top",
                    fontsize="x-small", color="0.25",
                    bbox={"boxstyle": "round", "fc": "white", "ec": "0.8", "alpha": 0.9})
    fig_no, what = (6, "velocity error") if quantity == "edot" else (7, "angular error")
    it_text = ", ".join(str(i) for i in sorted(its))
    fig.suptitle(f"Fig. {fig_no} of the paper: {what} of the screw (joint 1) for different "
                 f"values of $\\Lambda$\niteration {it_text}, joint-1 coordinate {coordinate}",
                 fontsize="medium")
    return fig
