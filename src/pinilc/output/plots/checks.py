"""The project's own figures (not in the paper): the control input of eq. (7), the step-size
convergence check, the controllers compared, and the adaptive estimate theta_hat.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from pinilc.errors import InvalidParameterError
from pinilc.output.plots.style import (
    JOINT_NAMES,
    OVERLAY_STYLES,
    _check_experiments,
    _coordinate,
    _iteration_colours,
    _iteration_key,
    _joint1_units,
    _require_trials,
    _subtitle,
    _trial_label,
    joint_units,
)

__all__ = ["baselines", "control_input", "step_convergence", "theta_history"]


def _stacked_per_iteration(trials, name: str, n_axes: int, figsize) -> tuple[Figure, list]:
    """A figure of ``n_axes`` stacked axes sharing t: column c of each trial's array ``name``
    against t on axis c, one colour per iteration (over the samples both arrays hold)."""
    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(n_axes, 1, sharex=True, squeeze=False)[:, 0]
    for trial, colour in zip(trials, _iteration_colours(len(trials)), strict=True):
        t = np.asarray(trial.t, dtype=float)
        y = np.asarray(getattr(trial, name), dtype=float)
        k = min(len(t), len(y))
        for c, ax in enumerate(axes):
            ax.plot(t[:k], y[:k, c], color=colour, lw=1.0, label=_trial_label(trial))
    return fig, axes


def control_input(experiment, *, figsize=(8.0, 7.5)) -> Figure:
    """The control input of eq. (7) per iteration: motor torque T (joint 1), tau_2 and tau_3.

    The command each trial applied (``Trial.tau``), in the experiment's command units: the
    motor torque T [N m] of the screw in ``screw_angle`` and ``nut_position`` (the nut force F
    [N] in ``direct``), the joint torques [N m] of shoulder and elbow; for eq. (7) this
    includes its switching term in sgn(e'). Not a figure of the paper.

    Parameters
    ----------
    experiment : Experiment
        Three stacked axes (one per joint), one curve per iteration.
    figsize : tuple of float
        Figure size [in].

    Returns
    -------
    matplotlib.figure.Figure
    """
    trials = _require_trials(experiment, "to draw its control input")
    coordinate = _coordinate(experiment)
    units = joint_units(coordinate, "tau")
    symbols = ("$F$" if coordinate == "direct" else "$T$", "$\\tau_2$", "$\\tau_3$")
    fig, axes = _stacked_per_iteration(trials, "tau", 3, figsize)
    for j, ax in enumerate(axes):
        ax.set_ylabel(f"{symbols[j]} [{units[j].split(' of ')[0]}]")
        what = units[0].split(" of ")[1] if j == 0 else "joint torque"
        ax.set_title(f"{JOINT_NAMES[j]}: {what}", fontsize="medium", loc="left")
        ax.grid(True, alpha=0.3)
        ax.axhline(0.0, color="0.5", lw=0.5)
    axes[-1].set_xlabel("t [s]")
    _iteration_key(fig, axes, trials)
    fig.suptitle("Control input per iteration (eq. (7); not a figure of the paper)\n"
                 f"{_subtitle(experiment)}", fontsize="medium")
    return fig


# --------------------------------------------------------------------------- step convergence
def _rows(table) -> list[dict]:
    if hasattr(table, "to_pylist"):  # pyarrow.Table
        table = table.to_pylist()
    elif hasattr(table, "to_dict") and not isinstance(table, Mapping):  # pandas.DataFrame
        table = table.to_dict("records")
    rows = list(table)
    need = ("coordinate", "dt", "iteration", "joint", "max_abs_e")
    for i, row in enumerate(rows):
        if not isinstance(row, Mapping) or any(k not in row for k in need):
            raise InvalidParameterError(f"table[{i}]", row,
                                        "a dict with keys " + ", ".join(need))
    if not rows:
        raise InvalidParameterError("table", rows, "at least one row {" + ", ".join(need) + "}")
    return rows


def step_convergence(table, *, figsize=(9.0, 8.5)) -> Figure:
    """Max |e_j| per iteration at several step sizes (dt, dt/2, dt/4): a check of the solver.

    Not a figure of the paper: it shows whether the reproduction's curves (Figs. 3-5) are
    converged in the integration step. One axes per joint and unit: joint 1 gets one axes per
    unit among the coordinates (m of nut travel for ``nut_position`` and ``direct``, rad of
    screw rotation for ``screw_angle``), so that no axis mixes metres and radians. Colour marks
    the coordinate, line style and marker the step; the legend sits outside the axes.

    Parameters
    ----------
    table : list of dict
        Rows ``{coordinate, dt, iteration, joint, max_abs_e}`` (joint 1..3, dt [s]); a pandas
        DataFrame or pyarrow Table with those columns is accepted too. One curve per
        (coordinate, dt), log scale.
    figsize : tuple of float
        Figure size [in].

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.lines import Line2D

    rows = _rows(table)
    groups: dict = {}
    for row in rows:
        key = (str(row["coordinate"]), float(row["dt"]))
        groups.setdefault(key, {}).setdefault(int(row["joint"]), []).append(
            (int(row["iteration"]), float(row["max_abs_e"])))
    coordinates = sorted({c for c, _ in groups})
    units1: dict[str, list[str]] = {}  # joint-1 unit -> coordinates drawn in it
    for c in coordinates:
        units1.setdefault(joint_units(c)[0], []).append(c)  # rejects an unknown coordinate
    panels = [(1, unit, cs) for unit, cs in units1.items()] + [(2, "rad", coordinates),
                                                               (3, "rad", coordinates)]
    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    colour = dict(zip(coordinates, _iteration_colours(len(coordinates)), strict=True))
    dts = sorted({dt for _, dt in groups}, reverse=True)  # dt, dt/2, dt/4
    markers = "os^Dv<>"
    styles = {dt: (OVERLAY_STYLES[k % len(OVERLAY_STYLES)][:2] + (markers[k % len(markers)],))
              for k, dt in enumerate(dts)}
    for ax, (joint, unit, cs) in zip(axes, panels, strict=True):
        for (coordinate, dt), joints in sorted(groups.items()):
            points = sorted(joints.get(joint, []))
            if coordinate not in cs or not points:
                continue
            x, y = zip(*points, strict=True)
            linestyle, width, marker = styles[dt]
            ax.plot(x, y, color=colour[coordinate], linestyle=linestyle, lw=width,
                    marker=marker, markersize=5, markerfacecolor="none",
                    label=f"{coordinate}, dt = {dt:.3g} s")
        where = f" ({', '.join(cs)})" if joint == 1 and len(units1) > 1 else ""
        ax.set_title(f"{JOINT_NAMES[joint - 1]}{where}", fontsize="medium", loc="left")
        ax.set_ylabel(f"max$_t$ $|e_{joint}|$ [{unit.split()[0]}]")
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
    axes[-1].set_xlabel("iteration")
    axes[-1].xaxis.set_major_locator(MaxNLocator(integer=True))
    handles = [Line2D([], [], color=colour[c], lw=2.0, label=c) for c in coordinates]
    handles += [Line2D([], [], color="0.3", linestyle=styles[dt][0], lw=styles[dt][1],
                       marker=styles[dt][2], markerfacecolor="none",
                       label=f"dt = {dt:.3g} s") for dt in dts]
    fig.legend(handles=handles, loc="outside right upper", fontsize="small",
               title="coordinate / step", title_fontsize="small")
    fig.suptitle("Step-size convergence: max |e| per iteration at dt, dt/2, dt/4\n"
                 "(a check of the reproduction, not a figure of the paper)", fontsize="medium")
    return fig


# --------------------------------------------------------------------------- baselines
def baselines(experiments, *, per_iteration: bool = False, figsize=(10.0, 4.5)) -> Figure:
    """Compare controllers: max_t |e_j| per joint, final iteration (bars) or per iteration.

    Not a figure of the paper; §I names the baselines (independent PD, PD+, computed torque,
    iterative learning) that the adaptive ILC of eq. (7) combines.

    Parameters
    ----------
    experiments : dict
        ``{label: Experiment}``, one bar (or curve) per label.
    per_iteration : bool
        False: one axes per joint with a bar per controller at its last iteration held.
        True: one axes per joint with a curve per controller over the iterations.
    figsize : tuple of float
        Figure size [in].

    Returns
    -------
    matplotlib.figure.Figure
    """
    experiments = _check_experiments(experiments, "one bar or curve per controller")
    coordinates = sorted({_coordinate(exp) for exp in experiments.values()})
    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(1, 3, squeeze=False)[0]
    colours = [colormaps["tab10"](k % 10) for k in range(len(experiments))]
    for k, (label, exp) in enumerate(experiments.items()):
        trials = _require_trials(exp, f"controller {label!r}")
        values = np.array([np.asarray(tr.max_abs_e, dtype=float) for tr in trials])
        last = trials[-1]
        status = "" if exp.status == "ok" else f" ({exp.status} at iteration {last.iteration})"
        for j, ax in enumerate(axes):
            if per_iteration:
                ax.plot([tr.iteration for tr in trials], values[:, j], marker="o", lw=1.0,
                        color=colours[k], label=f"{label}{status}")
            else:
                ax.bar(k, values[-1, j], color=colours[k], label=f"{label}{status}")
    for j, ax in enumerate(axes):
        unit = _joint1_units(coordinates, "e") if j == 0 else "rad"
        ax.set_ylabel(f"max$_t$ $|e_{j + 1}|$ [{unit}]")
        ax.set_title(JOINT_NAMES[j], fontsize="medium")
        ax.set_yscale("log")
        ax.grid(True, which="both", axis="y", alpha=0.3)
        if per_iteration:
            ax.set_xlabel("iteration")
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        else:
            ax.set_xticks(range(len(experiments)), list(experiments), rotation=30,
                          ha="right", fontsize="small")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside right upper", fontsize="small")
    what = "per iteration" if per_iteration else "at the final iteration"
    fig.suptitle(f"Controllers compared: max |e| per joint {what}\n(not a figure of the paper; "
                 "§I lists the baselines)", fontsize="medium")
    return fig


# --------------------------------------------------------------------------- theta
def theta_history(experiment, *, figsize=(8.0, 9.0)) -> Figure:
    """The adaptive estimate theta_hat_i(t) of eq. (7), each component over t, per iteration.

    theta_hat multiplies phi = [psi, sgn(e')] (eq. (7)); its first four components estimate
    zeta of eq. (2), the fifth the disturbance bound. Units are those of the matching column of
    phi (see :mod:`pinilc.model.paper`). Not a figure of the paper.

    Parameters
    ----------
    experiment : Experiment
        An adaptive ILC experiment (trials carrying ``theta`` (K, 5)); five stacked axes, one
        curve per iteration.
    figsize : tuple of float
        Figure size [in].

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    InvalidParameterError
        If no trial carries theta (the controller is not ``adaptive_ilc``).
    """
    trials = [tr for tr in _require_trials(experiment, "to draw theta")
              if tr.theta is not None]
    if not trials:
        controller = getattr(experiment.scenario, "controller", "?")
        raise InvalidParameterError("experiment", f"controller {controller!r} (no theta)",
                                    "an adaptive_ilc experiment whose trials carry theta")
    fig, axes = _stacked_per_iteration(trials, "theta", np.asarray(trials[0].theta).shape[1],
                                       figsize)
    for c, ax in enumerate(axes):
        ax.set_ylabel(f"$\\hat\\theta_{c + 1}$")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    _iteration_key(fig, axes, trials)
    fig.suptitle("Adaptive estimate $\\hat\\theta_i(t)$ of eq. (7) per iteration (not a figure "
                 f"of the paper)\n{_subtitle(experiment)}", fontsize="medium")
    return fig
