"""What every figure shares: joint names and units, labels, iteration colours, line styles, and
the checks of the data a figure is given.

Joint 1's unit follows the experiment's coordinate (:func:`joint_units`).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from matplotlib import colormaps
from matplotlib.cm import ScalarMappable
from matplotlib.colors import ListedColormap, Normalize, to_rgb
from matplotlib.figure import Figure

from pinilc.errors import InvalidParameterError

__all__ = ["ITERATION_COLOURS", "JOINT_NAMES", "MAX_LEGEND_ITERATIONS", "MIN_CONTRAST",
           "OVERLAY_STYLES", "contrast_on_white", "joint_units", "sweep_axis_label"]

JOINT_NAMES = ("joint 1 (lift)", "joint 2 (shoulder)", "joint 3 (elbow)")

#: Above this many iterations a colour bar replaces the per-iteration legend.
MAX_LEGEND_ITERATIONS = 12

_QUANTITIES = ("e", "edot")


# --------------------------------------------------------------------------- units and labels
def joint_units(coordinate: str, quantity: str = "e") -> tuple[str, str, str]:
    """Units of (joint 1, joint 2, joint 3) for ``quantity`` "e", "edot" or "tau".

    Parameters
    ----------
    coordinate : {"screw_angle", "nut_position", "direct"}
        The experiment's joint-1 coordinate.
    quantity : {"e", "edot", "tau"}
        Position error e = q_d - q, velocity error e' = q_d' - q', or the control input
        (joint 1: the motor torque T through the screw, the nut force F in ``direct``).

    Returns
    -------
    tuple of str
        e.g. ``("rad of screw rotation", "rad", "rad")`` for ``screw_angle`` and "e".
    """
    if quantity == "tau":
        if coordinate not in ("screw_angle", "nut_position", "direct"):
            joint_units(coordinate)  # raises, naming the coordinate
        first = "N of nut force" if coordinate == "direct" else "N m of motor torque"
        return first, "N m", "N m"
    _check_quantity(quantity)
    rate = "/s" if quantity == "edot" else ""
    if coordinate == "screw_angle":
        first = f"rad{rate} of screw rotation"
    elif coordinate in ("nut_position", "direct"):
        first = f"m{rate} of nut travel"
    else:
        raise InvalidParameterError("coordinate", coordinate,
                                    "one of 'screw_angle', 'nut_position', 'direct'")
    return first, f"rad{rate}", f"rad{rate}"


def _check_quantity(quantity: str) -> None:
    if quantity not in _QUANTITIES:
        raise InvalidParameterError("quantity", quantity, "'e' (position error) or 'edot' "
                                    "(velocity error), or 'tau' (control input) in joint_units")


def _symbol(quantity: str, joint: int) -> str:
    return f"$e_{joint}$" if quantity == "e" else f"$\\dot e_{joint}$"


def _coordinate(experiment) -> str:
    return getattr(experiment.scenario, "coordinate", "screw_angle")


def _joint1_units(coordinates, quantity: str) -> str:
    """Unit text of joint 1 for one or several coordinates."""
    units = []
    for c in coordinates:
        u = joint_units(c, quantity)[0]
        if u not in units:
            units.append(u)
    return " or ".join(units)


def _subtitle(experiment) -> str:
    s = experiment.scenario
    name = getattr(s, "name", "")
    controller = getattr(s, "controller", "?")
    status = "" if experiment.status == "ok" else f"; {experiment.status}: {experiment.message}"
    return f"{name}: {controller}, joint-1 coordinate {_coordinate(experiment)}{status}"


def _trial_label(trial) -> str:
    label = f"iteration {trial.iteration}"
    return label if trial.status == "ok" else f"{label} ({trial.status})"


def _require_trials(experiment, what: str) -> list:
    trials = list(getattr(experiment, "trials", None) or [])
    if not trials:
        raise InvalidParameterError("experiment", f"{len(trials)} trials",
                                    f"an Experiment holding at least one trial ({what})")
    return trials


def _check_experiments(experiments, what: str) -> dict:
    if not isinstance(experiments, Mapping) or not experiments:
        raise InvalidParameterError("experiments", experiments,
                                    f"a non-empty dict {{label: Experiment}} ({what})")
    return dict(experiments)


def sweep_axis_label(key: str) -> str:
    """Axis label of a swept scenario key with its unit from the key table: ``"friction [-]"``,
    ``"thread_angle [deg]"``; a text key (e.g. ``coordinate``) has no unit.

    Raises
    ------
    InvalidParameterError
        If ``key`` is not a scenario key.
    """
    from pinilc.sim.scenario import SCENARIO_KEYS

    spec = SCENARIO_KEYS.get(key)
    if spec is None:
        raise InvalidParameterError("key", key, "a scenario key (see docs/scenario.md)")
    if spec.kind == "str":
        return key
    return f"{key} [{spec.unit or '-'}]"


#: Iteration colours, in order: dark, distinct hues (Okabe-Ito and Paul Tol's palettes without
#: their yellows), each with a contrast of at least 3:1 against white (WCAG's threshold for
#: graphics), so that no curve fades into the background.
ITERATION_COLOURS = ("#0072B2", "#D55E00", "#009E73", "#AA3377", "#000000", "#CC6677",
                     "#332288", "#117733", "#882255", "#999933")
#: Minimum contrast ratio against white of every colour a curve is drawn in.
MIN_CONTRAST = 3.0

# for more iterations than ITERATION_COLOURS: magma from black up to where it still has a
# 3:1 contrast against white (about 0.65; its pale yellow end is left out)
_ITERATION_CMAP = ListedColormap(colormaps["magma"](np.linspace(0.0, 0.62, 256)),
                                 name="magma_iterations")


def contrast_on_white(colour) -> float:
    """WCAG 2 contrast ratio of ``colour`` against white (1 = invisible, 21 = black)."""
    def channel(x: float) -> float:
        return x / 12.92 if x <= 0.04045 else ((x + 0.055) / 1.055) ** 2.4

    r, g, b = to_rgb(colour)
    luminance = 0.2126 * channel(r) + 0.7152 * channel(g) + 0.0722 * channel(b)
    return 1.05 / (luminance + 0.05)


def _iteration_colours(n: int):
    if n <= len(ITERATION_COLOURS):
        return list(ITERATION_COLOURS[:n])
    return [_ITERATION_CMAP(0.0 if n == 1 else k / (n - 1)) for k in range(n)]


def _iteration_key(fig: Figure, axes, trials) -> None:
    """A legend for a few iterations, a colour bar for many."""
    if len(trials) <= MAX_LEGEND_ITERATIONS:
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside right upper", fontsize="small")
        return
    its = [tr.iteration for tr in trials]
    sm = ScalarMappable(norm=Normalize(min(its), max(its)), cmap=_ITERATION_CMAP)
    fig.colorbar(sm, ax=list(axes), label="iteration")


#: Line styles of the curves of Figs. 6-7 (and other overlays), in order: (linestyle,
#: linewidth, marker). Widths decrease so that a curve drawn on top of an earlier one leaves
#: the earlier one visible around it; markers are spaced and offset per curve.
OVERLAY_STYLES = (("-", 2.6, None), ("--", 1.8, "o"), (":", 1.8, "s"), ("-.", 1.4, "^"),
                  ((0, (5, 1, 1, 1)), 1.2, "D"), ((0, (1, 2)), 1.0, "v"))
