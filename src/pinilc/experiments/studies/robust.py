"""Study ``robust``: 100 iterations with random disturbance, eq. (7) against its
projection, leakage and dead-zone variants, with the paper's continuous-time law (implicit
step) and with a 10 kHz digital controller."""

from __future__ import annotations

import numpy as np

from pinilc.experiments.studies.drawing import (
    figure,
    iteration_axis,
    opening,
    semilog,
    status_text,
)
from pinilc.experiments.studies.running import (
    J1_UNIT,
    QUICK,
    SAMPLED_RATE,
    engine_counts,
    metric_array,
)
from pinilc.markdown import fmt, table
from pinilc.sim.scenario import Scenario

TITLE = "Robust adaptive laws: projection, leakage, dead zone"
DESCRIPTION = "projection, leakage and dead zone over 100 iterations"
KEEP = (-1,)

#: the two settings of the robust study: label -> (scenario changes, variants)
#: variants: label -> scenario changes
ROBUST_SETTINGS = {
    "continuous": (
        dict(coordinate="screw_angle"),
        {"plain (eq. (7))": dict(adaptation="plain"),
         "projection b=100": dict(adaptation="projection", theta_bound=100.0),
         "projection b=50": dict(adaptation="projection", theta_bound=50.0),
         "leakage 0.01": dict(adaptation="leakage", leakage=0.01),
         "deadzone 1e-3": dict(adaptation="deadzone", deadzone=1e-3)}),
    "sampled": (
        dict(coordinate="nut_position", control_rate=SAMPLED_RATE),
        {"plain (eq. (7))": dict(adaptation="plain"),
         "projection b=100": dict(adaptation="projection", theta_bound=100.0),
         "projection b=50": dict(adaptation="projection", theta_bound=50.0),
         "leakage 0.1": dict(adaptation="leakage", leakage=0.1),
         "deadzone 0.01": dict(adaptation="deadzone", deadzone=0.01)}),
}
#: the variant the study recommends (checked by the study's boundedness rule in both settings)
RECOMMENDED = "projection b=100"


def _base(quick: bool) -> Scenario:
    base = Scenario.paper().replace(iterations=3 if quick else 100)
    return base.replace(**QUICK) if quick else base


def plan(quick: bool = False) -> dict[str, Scenario]:
    """Every variant of :data:`ROBUST_SETTINGS` in both settings."""
    base = _base(quick)
    scen = {}
    for setting, (ch, variants) in ROBUST_SETTINGS.items():
        ch = dict(ch)
        if "control_rate" in ch:
            ch["dt"] = min(base.dt, 1.0 / ch["control_rate"])
        for label, vch in variants.items():
            scen[f"{setting} | {label}"] = base.replace(name=f"robust-{setting}-{label}", **ch,
                                                        **vch)
    return scen


def _bounded(e: np.ndarray, th5: np.ndarray, status: str, n_it: int) -> bool:
    """The robust study's rule (stated in its report)."""
    n = len(e)
    if status != "ok" or n != n_it:
        return False
    half = max(1, n // 2)
    first = e[:half].max(axis=0)
    second = e[half:].max(axis=0) if n > half else e[-1:].max(axis=0)
    t5_first = th5[:half].max()
    t5_second = th5[half:].max() if n > half else th5[-1]
    return bool(np.all(second <= 2.0 * first) and t5_second <= 1.05 * t5_first + 1e-9)


def measure(runs: dict, quick: bool = False) -> dict:
    """Per variant: errors, theta_5, the boundedness verdict and the cost against the plain law;
    the recommended variant's verdict."""
    n_it = _base(quick).iterations
    table_ = {}
    for setting in ROBUST_SETTINGS:
        keys = [k for k in runs if k.startswith(setting + " |")]
        ref_key = f"{setting} | plain (eq. (7))"
        ref = metric_array(runs[ref_key])
        # reference accuracy: the plain law's last 10 iterations, or, if it did not finish,
        # its best 10-iteration window
        win = min(10, len(ref))
        means = [ref[i:i + win].mean(axis=0) for i in range(0, len(ref) - win + 1)]
        ref_ok = runs[ref_key]["status"] == "ok" and len(ref) == n_it
        ref_acc = means[-1] if ref_ok else np.min(means, axis=0)
        for label in keys:
            s = runs[label]
            e = metric_array(s)
            th = s.get("theta")
            t5 = np.asarray(th["abs_max"])[:, 4] if th else np.full(len(e), np.nan)
            tail = e[-min(10, len(e)):].mean(axis=0)
            cost = (tail / np.maximum(ref_acc, 1e-300)).tolist()
            table_[label] = {"status": s["status"], "message": s["message"],
                             "iterations_done": len(e), "max_abs_e": e.tolist(),
                             "sup_max_abs_e": e.max(axis=0).tolist(),
                             "tail_mean": tail.tolist(), "theta5_max": t5.tolist(),
                             "theta_abs_max_last": th["abs_max"][-1] if th else None,
                             "bounded": _bounded(e, t5, s["status"], n_it),
                             "cost_vs_plain": cost, "wall_time": s["wall_time"]}
        table_[f"{setting} | reference accuracy"] = {"final_max_abs_e": ref_acc.tolist(),
                                                     "plain_finished": ref_ok}
    rec = [k for k in table_ if k.endswith("| " + RECOMMENDED)]
    ok = bool(rec) and all(table_[k]["bounded"] for k in rec)
    return {"runs": table_, "recommended": {"variant": RECOMMENDED, "bounded_everywhere": ok},
            "iterations": n_it, "engines": engine_counts(runs)}


def render(tables: dict) -> tuple[list[str], list]:
    """The report lines and ``[(name, figure, caption)]``, from :func:`measure`'s tables."""
    runs, n_it = tables["runs"], tables["iterations"]
    setting = (
        f"Setting: the paper's experiment for {n_it} iterations with its disturbance "
        "(d_m ~ U[-1, 1] drawn per iteration, seed 0), Kp = Kd = 10, Gamma = 15 I5, in two "
        "discretisations of the same law: **continuous** — the paper's continuous-time law "
        "as the project simulates it (implicit step, exact sgn, `screw_angle`); **sampled** — "
        f"a digital controller at {SAMPLED_RATE / 1000:g} kHz with zero-order hold in "
        "`nut_position` (the law and the theta update evaluated from the measured e' at "
        "each sample; `screw_angle` cannot be sampled at this rate, see the study "
        "`actuator`). The variants (`adaptation` key, laws in "
        "`pinilc.control.robust_adaptive_ilc`): projection of theta onto the box "
        "|theta_j| <= b, leakage theta_i = (1 - gamma_l) theta_{i-1} + Gamma phi^T e', dead "
        "zone (no update while every |e'_j| is below the width, rad/s or m/s).")
    L = opening(setting, tables["engines"])
    for setting in ROBUST_SETTINGS:
        rows = []
        for label, t in runs.items():
            if not label.startswith(setting + " |") or "reference accuracy" in label:
                continue
            rows.append([label.split(" | ")[1], status_text(t), t["iterations_done"]]
                        + [fmt(x) for x in t["sup_max_abs_e"]] + [fmt(x) for x in t["tail_mean"]]
                        + [fmt(x, 3) for x in t["cost_vs_plain"]]
                        + [fmt(t["theta5_max"][-1]), "yes" if t["bounded"] else "**no**"])
        ref = runs[f"{setting} | reference accuracy"]
        u1 = J1_UNIT["screw_angle" if setting == "continuous" else "nut_position"]
        L += [f"### {setting}", ""]
        L.append(table(["variant", "status", "iterations", f"sup max|e1| [{u1}]",
                        "sup max|e2| [rad]", "sup max|e3| [rad]", "max|e1| last 10",
                        "max|e2| last 10", "max|e3| last 10", "cost j1", "cost j2", "cost j3",
                        "max theta_5 last", "bounded"], rows))
        L.append("")
        L.append("Reference accuracy for the cost: the plain law's mean max|e_j| over "
                 + ("its last 10 iterations" if ref["plain_finished"] else
                    "its best 10-iteration window (it did not finish the run)")
                 + ": " + ", ".join(fmt(x) for x in ref["final_max_abs_e"]) + ".")
        L.append("")
    L.append(f"Rule: **bounded** if the run finished all {n_it} iterations, no joint's max|e_j| "
             "in the second half of the iterations exceeds twice its supremum over the first "
             "half, and max_t theta_5 in the second half stays within 5 % of its first-half "
             "maximum. **Cost** = the variant's mean max|e_j| over its last 10 iterations "
             "divided by the plain law's reference accuracy (1 = no cost, > 1 = less "
             "accurate).")
    L.append("")
    ok = tables["recommended"]["bounded_everywhere"]
    L.append(f"Recommended variant: **{RECOMMENDED}** (`adaptation = \"projection\"`, "
             "`theta_bound = 100`, the scenario default); by the rule above it is "
             + ("bounded in both settings." if ok else "NOT bounded in every setting (see "
                                                         "the tables)."))
    L.append("")
    figs = []
    for setting in ROBUST_SETTINGS:
        fig, axes = figure(1, 4, figsize=(15.0, 4.0))
        for label, t in runs.items():
            if not label.startswith(setting + " |") or "reference accuracy" in label:
                continue
            e = np.asarray(t["max_abs_e"], dtype=float)
            it = np.arange(1, len(e) + 1)
            name = label.split(" | ")[1]
            for j in range(3):
                semilog(axes[0, j], it, e[:, j], label=name)
            if t["theta_abs_max_last"] is not None:
                semilog(axes[0, 3], it, t["theta5_max"], label=name)
        for j in range(3):
            axes[0, j].set_title(f"{setting}: max |e_{j + 1}|", fontsize=9)
        axes[0, 3].set_title("max_t theta_5", fontsize=9)
        for ax in axes[0]:
            iteration_axis(ax, n_it)
            ax.grid(True, which="both", alpha=0.3)
        axes[0, 3].legend(fontsize=7)
        figs.append((f"robust_{setting}", fig, f"robust variants over {n_it} iterations "
                     f"({setting}): max |e_j| per iteration and the switching gain theta_5"))
    return L, figs


__all__ = ["DESCRIPTION", "KEEP", "RECOMMENDED", "ROBUST_SETTINGS", "TITLE", "measure", "plan",
           "render"]
