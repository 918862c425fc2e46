"""The engines' table of a desired motion on the integration grid, for any motion given by its
``position``, ``velocity`` and ``acceleration`` (the file and the exciting trajectories; the
paper's and the sine motion fill theirs in numba, :mod:`pinilc.sim.trajectories.motion`).
"""

from __future__ import annotations

import numpy as np


def sampled_table(traj, n_steps: int, h: float) -> np.ndarray:
    """The engines' table (:func:`fill_table`'s layout, any n) of a motion given by its
    ``position``, ``velocity`` and ``acceleration`` at the grid's times."""
    k = np.arange(n_steps + 1)
    t = np.where(k == 0, 0.0, (k - 1) * h + h)
    n = traj.n
    table = np.empty((n_steps + 1, 3 * n + 1))
    table[:, :n] = traj.position(t)
    table[:, n:2 * n] = traj.velocity(t)
    table[:, 2 * n:3 * n] = traj.acceleration(t)
    table[:, 3 * n] = np.sin(k * h)
    return table


__all__ = ["sampled_table"]
