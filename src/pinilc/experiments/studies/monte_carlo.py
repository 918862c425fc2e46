"""Study ``monte_carlo``: >= 100 disturbance seeds of the paper's experiment,
median and 5-95 % band of max|e_j| per iteration (a sweep over seeds with
:func:`pinilc.experiments.sweep.run_sweep`, which this study runs in place of the pool)."""

from __future__ import annotations

import math

import numpy as np

from pinilc.experiments.studies.drawing import figure, iteration_axis, semilog
from pinilc.experiments.studies.running import J1_UNIT, QUICK, default_workers, with_engine
from pinilc.markdown import fmt, table
from pinilc.sim.engines import select_engine
from pinilc.sim.scenario import COORDINATES, Scenario

TITLE = "Monte Carlo over the disturbance draws"
DESCRIPTION = "100 disturbance seeds: median and 5-95 % band"


def seeds(quick: bool) -> int:
    """Disturbance seeds per coordinate."""
    return 6 if quick else 100


def plan(quick: bool = False) -> dict[str, Scenario]:
    """The paper's experiment per coordinate (each run over :func:`seeds` seeds)."""
    base = with_engine(Scenario.paper().replace(name="monte_carlo"))
    if quick:
        base = base.replace(iterations=3, **QUICK)
    return {c: base.replace(coordinate=c) for c in COORDINATES}


def run(scenarios: dict[str, Scenario], out, *, quick: bool = False, workers=None,
        progress: bool = False) -> dict:
    """The sweep over coordinates x seeds (its raw table in ``out/sweep``)."""
    from pinilc.experiments.sweep import run_sweep

    base = Scenario.paper().replace(name="monte_carlo")
    engine = select_engine(with_engine(base))
    base = next(iter(scenarios.values())).replace(coordinate=base.coordinate)
    workers = default_workers() if workers is None else workers
    sweep = run_sweep(base, {"coordinate": list(scenarios)}, seeds(quick), out / "sweep",
                      workers=workers, quiet=not progress)
    rows = sweep.to_rows() if hasattr(sweep, "to_rows") else sweep.table.to_pylist()
    return {"rows": rows, "engine": engine, "wall_time": getattr(sweep, "wall_time", None),
            "iterations": base.iterations, "coordinates": list(scenarios)}


def measure(results: dict, quick: bool = False) -> dict:
    """Per coordinate: the 5/50/95 % percentiles and the worst seed per iteration and joint,
    and the share of seeds whose error falls at every iteration."""
    rows, n_it = results["rows"], results["iterations"]
    stats = {}
    for c in results["coordinates"]:
        sel = [r for r in rows if r.get("coordinate") == c and r.get("iteration") is not None]
        bad = {r["seed"] for r in rows if r.get("coordinate") == c and r["status"] != "ok"}
        ok_seeds = sorted({r["seed"] for r in sel} - bad)
        E = np.full((len(ok_seeds), n_it, 3), np.nan)
        index = {s: k for k, s in enumerate(ok_seeds)}
        for r in sel:
            if r["seed"] in index:
                for j in range(3):
                    E[index[r["seed"]], r["iteration"] - 1, j] = r[f"max_abs_e_{j + 1}"]
        q = (np.nanpercentile(E, [5, 50, 95], axis=0) if len(ok_seeds)
             else np.full((3, n_it, 3), np.nan))
        mono = (np.all(np.diff(E, axis=1) <= 0, axis=1).mean(axis=0).tolist() if len(ok_seeds)
                else [math.nan] * 3)
        worst = np.nanmax(E, axis=0) if len(ok_seeds) else np.full((n_it, 3), np.nan)
        stats[c] = {"seeds": len(ok_seeds), "failed_or_diverged": sorted(bad),
                    "p5": q[0].tolist(), "median": q[1].tolist(), "p95": q[2].tolist(),
                    "max": worst.tolist(), "monotone_fraction": mono,
                    "final_ratio_p95_p5": (q[2][-1] / np.maximum(q[0][-1], 1e-300)).tolist()}
    return {"stats": stats, "engine": results["engine"], "sweep_wall_time": results["wall_time"],
            "n_seeds": seeds(quick), "iterations": n_it}


def render(tables: dict) -> tuple[list[str], list]:
    """The report lines and ``[(name, figure, caption)]``, from :func:`measure`'s tables."""
    stats, n_seeds, n_it = tables["stats"], tables["n_seeds"], tables["iterations"]
    coords = list(stats)
    L = [f"Setting: the paper's experiment (5 iterations of 4 s, eq. (7), paper gains) with "
         f"{n_seeds} seeds of the disturbance draws (d_m ~ U[-1, 1] per iteration; seeds "
         f"0..{n_seeds - 1}), engine `{tables['engine']}`, coordinates "
         + ", ".join(f"`{c}`" for c in coords)
         + ". The sweep (`pinilc.experiments.sweep.run_sweep`) keeps its raw table in "
         "`sweep/results.parquet`.", ""]
    for c, st in stats.items():
        bad = st["failed_or_diverged"]
        L.append(f"### `{c}` — {st['seeds']} seeds" + (f", {len(bad)} diverged/failed" if bad
                                                        else ""))
        L.append("")
        q = [st["p5"], st["median"], st["p95"]]
        worst, mono = st["max"], st["monotone_fraction"]
        trs = [[i + 1] + [f"{fmt(q[1][i][j])} [{fmt(q[0][i][j])}, {fmt(q[2][i][j])}]"
                          for j in range(3)] + [fmt(worst[i][j]) for j in range(3)]
               for i in range(n_it)]
        L.append(table(["iteration", f"max|e1| [{J1_UNIT[c]}] median [5 %, 95 %]",
                        "max|e2| [rad] median [5 %, 95 %]", "max|e3| [rad] median [5 %, 95 %]",
                        "worst e1", "worst e2", "worst e3"], trs))
        L.append("")
        L.append("Share of seeds whose max|e_j| decreases at every iteration: "
                 + ", ".join(f"joint {j + 1}: {100 * mono[j]:.0f} %" for j in range(3)) + ".")
        L.append("")
    fig, axes = figure(len(coords), 3, figsize=(13.0, 3.6 * len(coords)))
    for ci, c in enumerate(coords):
        st = stats[c]
        it = np.arange(1, n_it + 1)
        for j in range(3):
            ax = axes[ci, j]
            p5, med, p95 = (np.asarray(st[k], dtype=float)[:, j]
                            for k in ("p5", "median", "p95"))
            ax.fill_between(it, p5, p95, alpha=0.3, label="5-95 %")
            semilog(ax, it, med, marker="o", label="median")
            semilog(ax, it, np.asarray(st["max"], dtype=float)[:, j], ls=":", color="k",
                    label="worst")
            ax.set_title(f"{c}: max |e_{j + 1}| over {st['seeds']} seeds", fontsize=9)
            ax.set_yscale("log")
            ax.grid(True, which="both", alpha=0.3)
            iteration_axis(ax, n_it)
    axes[0, 0].legend(fontsize=7)
    return L, [("monte_carlo_bands", fig, "median and 5-95 % band of max |e_j| per iteration "
                "over the disturbance seeds (dotted: the worst seed)")]


__all__ = ["DESCRIPTION", "TITLE", "measure", "plan", "render", "run", "seeds"]
