"""The paper's figures (Figs. 3-7) and the project's extra checks, drawn with matplotlib.

Every function returns a :class:`matplotlib.figure.Figure` built without :mod:`matplotlib.pyplot`
(so it works under any backend, Agg included, in threads and in loops without piling up open
figures) and never calls ``plt.show()``. In a notebook, with ``%matplotlib inline`` active, a
figure returned as a cell's last value is drawn inline; in a script, write it with
:func:`save_figure`.

=====================  ==============================================================
function               figure
=====================  ==============================================================
position_errors        Fig. 3: e_j(t) of every joint, one curve per iteration
velocity_errors        Fig. 4: e'_j(t) of every joint, one curve per iteration
control_input          the command of eq. (7): motor torque T (or F), tau_2, tau_3 per iteration
max_errors             Fig. 5: max |e_j| and max |e'_j| per joint over the iterations
screw_errors           Figs. 6 and 7: joint-1 e' or e at one iteration, for several Lambdas
step_convergence       check: max |e| per iteration at dt, dt/2, dt/4 (not in the paper)
baselines              comparison of controllers: max |e| per joint (not in the paper)
theta_history          adaptive estimate theta_hat(t) of eq. (7) per iteration
=====================  ==============================================================

==========  =======================================================================
module      holds
==========  =======================================================================
``paper``   Figs. 3-7
``checks``  the project's own figures: control input, step convergence, baselines, theta
``style``   joint names and units, labels, iteration colours, line styles
``save``    :func:`save_figure`
==========  =======================================================================

Units follow the experiment's joint-1 coordinate: ``screw_angle`` puts joint 1 in rad of screw
rotation (eq. (8) literally), ``nut_position`` and ``direct`` in m of nut travel; joints 2 and 3
are in rad. Only the attributes of :class:`~pinilc.sim.results.experiment.Trial` and
:class:`~pinilc.sim.results.experiment.Experiment` listed in the data contract are used.
"""

from __future__ import annotations

from pinilc.output.plots.checks import baselines, control_input, step_convergence, theta_history
from pinilc.output.plots.paper import (
    COINCIDE_RTOL,
    max_errors,
    position_errors,
    screw_errors,
    velocity_errors,
)
from pinilc.output.plots.save import save_figure
from pinilc.output.plots.style import (
    ITERATION_COLOURS,
    JOINT_NAMES,
    MAX_LEGEND_ITERATIONS,
    MIN_CONTRAST,
    OVERLAY_STYLES,
    _iteration_colours,  # noqa: F401 - as before the split (the colour tests call it)
    contrast_on_white,
    joint_units,
    sweep_axis_label,
)

__all__ = [
    "COINCIDE_RTOL", "ITERATION_COLOURS", "JOINT_NAMES", "MAX_LEGEND_ITERATIONS", "MIN_CONTRAST",
    "OVERLAY_STYLES", "baselines", "contrast_on_white", "control_input", "joint_units",
    "max_errors", "position_errors", "save_figure", "screw_errors", "step_convergence",
    "sweep_axis_label", "theta_history", "velocity_errors",
]
