"""Figures of a finished sweep: the heat map (or curve) of a metric and the convergence bands."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pinilc.errors import InvalidParameterError
from pinilc.experiments.sweep.store import SweepResult, _read_info, table_joints
from pinilc.sim.results.experiment import METRIC_NAMES


def plot_sweep(out: Path, metric: str = "max_abs_e", joint: int = 1,
               iteration: int = -1) -> list[Path]:
    """Draw a finished sweep: a heat map of ``metric`` and convergence bands over the seeds.

    * Heat map: the metric of ``joint`` at ``iteration`` against the first two swept keys
      (e.g. friction x thread_angle), median over the seeds (and over any further swept keys);
      a cell where some runs diverged or failed is marked "x n". With one swept key, a curve of
      the median and the 5-95 % band against it instead; with none, no heat map.
    * Convergence bands: per iteration, the median and the 5-95 % band over the seeds (and the
      other keys) of the metric, one band per value of the first swept key.

    Only trials with status "ok" enter; a diverged or failed run is missing from its cell.

    Parameters
    ----------
    out : pathlib.Path
        A finished sweep directory (``results.parquet`` and ``sweep.json``).
    metric : {"max_abs_e", "max_abs_edot", "rms_e", "rms_edot"}
        Metric of :class:`pinilc.sim.results.experiment.Trial`.
    joint : {1, 2, 3}
        Joint (1 lift, 2 shoulder, 3 elbow).
    iteration : int
        1-based iteration of the heat map; -1 = each run's last iteration.

    Returns
    -------
    list of pathlib.Path
        ``sweep_heatmap_<metric>_j<joint>.png/.svg`` (if drawn) and
        ``sweep_convergence_<metric>_j<joint>.png/.svg`` in ``out``.
    """
    from matplotlib.figure import Figure

    from pinilc.output.plots import joint_units, save_figure, sweep_axis_label

    if metric not in METRIC_NAMES:
        raise InvalidParameterError("metric", metric, "one of " + ", ".join(METRIC_NAMES))
    if isinstance(joint, bool) or not isinstance(joint, (int, np.integer)) or joint < 1:
        raise InvalidParameterError("joint", joint, "a 1-based joint number")
    if (isinstance(iteration, bool) or not isinstance(iteration, (int, np.integer))
            or (iteration < 1 and iteration != -1)):
        raise InvalidParameterError("iteration", iteration, "a 1-based iteration or -1 (last)")
    out = Path(out)
    result = SweepResult.load(out)
    n_joints = table_joints(result.table)
    if joint > n_joints:
        raise InvalidParameterError("joint", joint, f"a 1-based joint number <= {n_joints} "
                                    "(the sweep's robot)")
    info = _read_info(out)
    keys = list(result.grid)
    rows = result.to_rows()
    col = f"{metric}_{joint}"
    n_iter_base = int(info["base"]["iterations"])

    def label(v) -> str:
        if isinstance(v, list):
            return "[" + ", ".join(f"{x:.4g}" for x in v) + "]"
        if isinstance(v, float):
            return f"{v:.6g}"
        return str(v)

    def groups(key: str) -> list:
        return list(result.grid[key])

    def key_of(v):
        return tuple(v) if isinstance(v, list) else v

    # the value of each run at the heat-map iteration (NaN if missing / not ok)
    by_point: dict[str, dict] = {}
    for r in rows:
        d = by_point.setdefault(r["point_id"], {"row": r, "iters": {}})
        if r["iteration"] is not None and r["status"] == "ok" and r[col] is not None:
            d["iters"][int(r["iteration"])] = float(r[col])
    coordinate = info["base"]["coordinate"]
    unit = ("" if "coordinate" in keys else
            f" [{joint_units(coordinate, 'edot' if 'edot' in metric else 'e')[joint - 1]}]")
    ylabel = f"{metric} joint {joint}{unit}"
    files: list[Path] = []
    stem = f"{metric}_j{joint}"

    def final_value(d) -> float:
        n = int(d["row"]["iterations"]) if "iterations" in keys else n_iter_base
        it = n if iteration == -1 else int(iteration)
        return d["iters"].get(it, math.nan)

    it_text = "last iteration" if iteration == -1 else f"iteration {iteration}"
    n_seeds = len(result.seeds)
    if len(keys) >= 2:
        kx, ky = keys[0], keys[1]
        xs, ys = groups(kx), groups(ky)
        cells = {(key_of(x), key_of(y)): [] for x in xs for y in ys}
        for d in by_point.values():
            r = d["row"]
            cells[(key_of(r[kx]), key_of(r[ky]))].append(final_value(d))
        grid = np.full((len(ys), len(xs)), np.nan)
        missing = np.zeros((len(ys), len(xs)), dtype=int)
        for i, y in enumerate(ys):
            for j, x in enumerate(xs):
                vals = np.array(cells[(key_of(x), key_of(y))], dtype=float)
                ok = vals[np.isfinite(vals)]
                missing[i, j] = vals.size - ok.size
                if ok.size:
                    grid[i, j] = np.median(ok)
        fig = Figure(figsize=(max(7.0, 1.2 * len(xs) + 3.0), max(4.0, 0.7 * len(ys) + 2.5)),
                     layout="constrained")
        ax = fig.add_subplot()
        finite = grid[np.isfinite(grid)]
        norm = None
        if finite.size and finite.min() > 0 and finite.max() / finite.min() > 10:
            from matplotlib.colors import LogNorm

            norm = LogNorm(finite.min(), finite.max())
        from matplotlib import colormaps

        im = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto", norm=norm,
                       cmap=colormaps["viridis"].with_extremes(bad="0.8"))
        for i in range(len(ys)):
            for j in range(len(xs)):
                value = grid[i, j]
                text = "" if not np.isfinite(value) else f"{value:.3g}"
                if missing[i, j]:
                    text += f"\nx {missing[i, j]}"
                rgb = im.cmap(im.norm(value))[:3] if np.isfinite(value) else (0.8,) * 3
                dark = 0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2] < 0.5
                ax.text(j, i, text.strip(), ha="center", va="center", fontsize=7,
                        color="w" if dark else "k")
        ax.set_xticks(range(len(xs)), [label(x) for x in xs])
        ax.set_yticks(range(len(ys)), [label(y) for y in ys])
        ax.set_xlabel(sweep_axis_label(kx))
        ax.set_ylabel(sweep_axis_label(ky))
        others = f" and {', '.join(keys[2:])}" if len(keys) > 2 else ""
        ax.set_title(f"{metric}, joint {joint}, {it_text}: median over {n_seeds} seed(s)"
                     f"{others}\n(x n: runs diverged or failed; grey: none ok)", fontsize=9)
        fig.colorbar(im, ax=ax, label=ylabel)
        files += save_figure(fig, out / f"sweep_heatmap_{stem}")
    elif len(keys) == 1:
        kx = keys[0]
        xs = groups(kx)
        fig = Figure(figsize=(6.5, 4.0), layout="constrained")
        ax = fig.add_subplot()
        med, lo, hi = [], [], []
        for x in xs:
            vals = np.array([final_value(d) for d in by_point.values()
                             if key_of(d["row"][kx]) == key_of(x)], dtype=float)
            vals = vals[np.isfinite(vals)]
            med.append(np.median(vals) if vals.size else np.nan)
            lo.append(np.percentile(vals, 5) if vals.size else np.nan)
            hi.append(np.percentile(vals, 95) if vals.size else np.nan)
        pos = np.arange(len(xs))
        ax.plot(pos, med, "o-", label="median")
        ax.fill_between(pos, lo, hi, alpha=0.3, label="5-95 %")
        ax.set_xticks(pos, [label(x) for x in xs])
        ax.set_xlabel(sweep_axis_label(kx))
        ax.set_ylabel(ylabel)
        ax.set_title(f"{metric}, joint {joint}, {it_text}: over {n_seeds} seed(s)", fontsize=9)
        ax.legend()
        files += save_figure(fig, out / f"sweep_heatmap_{stem}")

    # convergence bands
    fig = Figure(figsize=(7.0, 4.5), layout="constrained")
    ax = fig.add_subplot()
    bands = [(None, "all runs")] if not keys else [(v, f"{keys[0]} = {label(v)}")
                                                 for v in groups(keys[0])]
    lows, highs = [], []
    for value, name in bands:
        per_iter: dict[int, list] = {}
        for d in by_point.values():
            if value is not None and key_of(d["row"][keys[0]]) != key_of(value):
                continue
            for it, v in d["iters"].items():
                per_iter.setdefault(it, []).append(v)
        if not per_iter:
            continue
        its = np.array(sorted(per_iter))
        stats = np.array([np.percentile(per_iter[i], [5, 50, 95]) for i in its])
        lows.append(stats.min())
        highs.append(stats.max())
        runs = max(len(v) for v in per_iter.values())
        (line,) = ax.plot(its, stats[:, 1], "o-", label=f"{name} ({runs} runs)")
        ax.fill_between(its, stats[:, 0], stats[:, 2], color=line.get_color(), alpha=0.2)
    if lows and min(lows) > 0 and max(highs) / min(lows) > 10:
        ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel(ylabel)
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.set_title(f"{metric}, joint {joint}: median and 5-95 % band over the seeds"
                 + (f" and {', '.join(keys[1:])}" if len(keys) > 1 else "")
                 + "\n(trials that ran to their end)", fontsize=9)
    if ax.lines:
        ax.legend(fontsize=8)
    files += save_figure(fig, out / f"sweep_convergence_{stem}")
    return files


__all__ = ["plot_sweep"]
