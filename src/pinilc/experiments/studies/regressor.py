"""Study ``regressor``: eq. (7)'s psi against the full-dynamics
base-parameter regressor ILC."""

from __future__ import annotations

import numpy as np

from pinilc.control.regressor_ilc import default_rate
from pinilc.experiments.studies.drawing import figure, iteration_axis, semilog, status_text
from pinilc.experiments.studies.running import QUICK, integration_floor, metric_array
from pinilc.markdown import fmt, table
from pinilc.sim.scenario import COORDINATES, Scenario

TITLE = "Full-dynamics parameterisation: regressor ILC vs eq. (7)"
DESCRIPTION = "full-dynamics base-parameter regressor ILC vs psi"
KEEP = (1, -1)


def _base(quick: bool) -> Scenario:
    base = Scenario.paper().replace(iterations=2 if quick else 10)
    return base.replace(**QUICK) if quick else base


def plan(quick: bool = False) -> dict[str, Scenario]:
    """Three laws (eq. (7), regressor ILC, regressor ILC without sgn) in every coordinate."""
    base = _base(quick)
    ctrls = {"eq. (7) psi": dict(controller="adaptive_ilc"),
             "regressor ILC": dict(controller="regressor_ilc"),
             "regressor ILC, no sgn": dict(controller="regressor_ilc",
                                           gamma=base.gamma[:4] + (0.0,))}
    return {f"{c} | {name}": base.replace(name=f"regressor-{c}-{i}", coordinate=c, **ch)
            for c in COORDINATES for i, (name, ch) in enumerate(ctrls.items())}


def measure(runs: dict, quick: bool = False) -> dict:
    """Per run the errors, the iteration that reaches 10x the floor and the estimates."""
    base = _base(quick)
    thresh = 10.0 * integration_floor(base)
    table_ = {}
    out: dict = {}
    for label, s in runs.items():
        e = metric_array(s)
        reach = []
        for j in range(3):
            hit = np.flatnonzero(e[:, j] <= thresh[j])
            reach.append(int(hit[0]) + 1 if hit.size else None)
        table_[label] = {"status": s["status"], "message": s["message"],
                         "max_abs_e": e.tolist(), "rms_e": s["metrics"]["rms_e"],
                         "reach": reach, "estimates": s.get("estimates"),
                         "nominal_parameters": s.get("nominal_parameters"),
                         "wall_time": s["wall_time"]}
    out["runs"] = table_
    out["threshold"] = thresh.tolist()
    for label, t in table_.items():
        if t["estimates"]:
            out.setdefault("parameter_names", runs[label].get("parameter_names") or [])
    # the rate the law runs at (regressor_rate unset: the controller's default by robot)
    out["setting"] = {"iterations": base.iterations, "regressor_rate": default_rate(base)}
    return out


def render(tables: dict) -> tuple[list[str], list]:
    """The report lines and ``[(name, figure, caption)]``, from :func:`measure`'s tables."""
    runs, thresh, st = tables["runs"], tables["threshold"], tables["setting"]
    n_it = st["iterations"]
    L = [f"Setting: the paper's experiment (d_m ~ U[-1, 1], seed 0) for {n_it} iterations in "
         "each coordinate with three laws: eq. (7) (psi of eq. (2), theta(t) learnt pointwise); "
         "the regressor ILC (Pinocchio's joint-torque regressor Y(q, q', q''_d) reduced to the "
         "5 base parameters M, ZZ2R, MX3, MY3, ZZ3, time-invariant estimates learnt by the "
         f"differential law with rate lambda_p = {st['regressor_rate']:g} 1/s, plus eq. (7)'s "
         "pointwise sgn(e') gain); and the regressor ILC without the sgn term (gamma_5 = 0). "
         "Kp = Kd = 10, Gamma = 15 as in the paper. See `pinilc.control.regressor_ilc`.", ""]
    rows = []
    for label, t in runs.items():
        e = t["max_abs_e"]
        rows.append([label, status_text(t)] + [fmt(x) for x in e[0]] + [fmt(x) for x in e[-1]]
                    + [str(x) if x is not None else f"> {len(e)}" for x in t["reach"]]
                    + [fmt(t["wall_time"], 3)])
    L.append(table(["coordinate | law", "status", "max|e1| it 1", "max|e2| it 1",
                    "max|e3| it 1", "max|e1| last", "max|e2| last", "max|e3| last",
                    "it. to 10x floor j1", "j2", "j3", "wall time [s]"], rows))
    L.append("")
    L.append("Convergence speed: the first iteration whose max|e_j| is within 10x the "
             "integration floor (" + ", ".join(fmt(x) for x in thresh) + " for joints 1-3); "
             "the floor is dt/2 max_t|q'_jd(t) - q'_jd(0)|, what remains when the velocity "
             "tracks exactly.")
    L.append("")
    est_rows = [[label] + [f"{fmt(a)} ({fmt(b)})"
                           for a, b in zip(t["estimates"][-1], t["nominal_parameters"])]
                for label, t in runs.items() if t["estimates"]]
    names = tables.get("parameter_names", [])
    if est_rows:
        L.append("Base-parameter estimates p_i(T) after the last iteration (true value in "
                 "brackets); MY3 = 0 for the thin-rod forearm:")
        L.append("")
        L.append(table(["run"] + [f"`{n}`" for n in names], est_rows))
        L.append("")
    figs = []
    fig, axes = figure(3, 3, figsize=(13.0, 10.0))
    for ci, c in enumerate(COORDINATES):
        for label, t in runs.items():
            if not label.startswith(c + " |"):
                continue
            e = np.asarray(t["max_abs_e"], dtype=float)
            it = np.arange(1, len(e) + 1)
            for j in range(3):
                semilog(axes[ci, j], it, e[:, j], label=label.split(" | ")[1])
        for j in range(3):
            axes[ci, j].set_title(f"{c}: max |e_{j + 1}|", fontsize=9)
            axes[ci, j].axhline(thresh[j], color="grey", lw=0.8, ls=":")
            axes[ci, j].grid(True, which="both", alpha=0.3)
            iteration_axis(axes[ci, j], n_it)
    axes[0, 2].legend(fontsize=7)
    figs.append(("regressor_errors", fig, "max |e_j| per iteration: eq. (7)'s psi against the "
                 "full-dynamics regressor (dotted: 10x the integration floor)"))
    est = [(label, t) for label, t in runs.items() if t["estimates"]]
    if est:
        fig, axes = figure(1, len(est[0][1]["nominal_parameters"]), figsize=(15.0, 3.6),
                           sharex=False)
        for label, t in est:
            p = np.asarray(t["estimates"])
            it = np.arange(1, len(p) + 1)
            for k in range(p.shape[1]):
                axes[0, k].plot(it, p[:, k], marker=".", label=label)
        for k, nom in enumerate(est[0][1]["nominal_parameters"]):
            axes[0, k].axhline(nom, color="k", lw=0.8, ls="--")
            axes[0, k].set_title(names[k] if k < len(names) else f"p{k}", fontsize=8)
            iteration_axis(axes[0, k], n_it)
        axes[0, 0].legend(fontsize=6)
        figs.append(("regressor_estimates", fig, "base-parameter estimates at the end of each "
                     "trial (dashed: the true values)"))
    return L, figs


__all__ = ["DESCRIPTION", "KEEP", "TITLE", "measure", "plan", "render"]
