"""Study ``mismatch``: the plant's masses, lengths and friction perturbed by
+-20 % while every controller keeps the nominal model: adaptive ILC against computed torque
and PD+."""

from __future__ import annotations

import numpy as np

from pinilc.experiments.studies.drawing import figure, opening, status_text
from pinilc.experiments.studies.running import QUICK, engine_counts, metric_array
from pinilc.markdown import fmt, table
from pinilc.sim.scenario import Scenario

TITLE = "Model mismatch: +-20 % masses, lengths, friction"
DESCRIPTION = "+-20 % masses, lengths, friction: ILC vs computed torque"
KEEP = (-1,)

#: the perturbed plants of the mismatch study: label -> scenario changes
MISMATCH_CASES = {
    "nominal": {},
    "masses +20 %": dict(plant_mass_scale=1.2),
    "masses -20 %": dict(plant_mass_scale=0.8),
    "lengths +20 %": dict(plant_length_scale=1.2),
    "lengths -20 %": dict(plant_length_scale=0.8),
    "friction +20 %": dict(plant_friction_scale=1.2),
    "friction -20 %": dict(plant_friction_scale=0.8),
    "all +20 %": dict(plant_mass_scale=1.2, plant_length_scale=1.2, plant_friction_scale=1.2),
    "all -20 %": dict(plant_mass_scale=0.8, plant_length_scale=0.8, plant_friction_scale=0.8),
}
#: the controllers compared under mismatch: label -> scenario changes
MISMATCH_CONTROLLERS = {
    "adaptive ILC (eq. (7))": dict(controller="adaptive_ilc"),
    "computed torque (Kp=Kd=10)": dict(controller="computed_torque"),
    "computed torque (Kp=1e4, Kd=200)": dict(controller="computed_torque", kp=(1e4,) * 3,
                                             kd=(200.0,) * 3),
    "PD+ (Kp=Kd=10)": dict(controller="pd_plus"),
}


def _setting(quick: bool):
    """The base scenario, the plants without disturbance and those with it."""
    base = Scenario.paper()
    cases = MISMATCH_CASES
    if quick:
        base = base.replace(iterations=2, **QUICK)
        cases = {k: MISMATCH_CASES[k] for k in ("nominal", "masses +20 %", "all -20 %")}
    dist_cases = {k: cases[k] for k in ("nominal", "all +20 %", "all -20 %") if k in cases}
    return base, ((0.0, cases), (base.disturbance_amplitude, dist_cases))


def plan(quick: bool = False) -> dict[str, Scenario]:
    """Every controller on every perturbed plant, without and with the disturbance."""
    base, groups = _setting(quick)
    scen = {}
    for amp, cs in groups:
        for i, (case, ch) in enumerate(cs.items()):
            for k, (cl, cc) in enumerate(MISMATCH_CONTROLLERS.items()):
                scen[f"d={amp:g} | {case} | {cl}"] = base.replace(
                    name=f"mismatch-{amp:g}-{i}-{k}", disturbance_amplitude=amp, **ch, **cc)
    return scen


def measure(runs: dict, quick: bool = False) -> dict:
    """Per run the final errors and their ratio to the nominal plant's; the worst case per
    controller."""
    base, groups = _setting(quick)
    table_ = {}
    for amp, cs in groups:
        for cl in MISMATCH_CONTROLLERS:
            ref = metric_array(runs[f"d={amp:g} | nominal | {cl}"])[-1]
            for case in cs:
                key = f"d={amp:g} | {case} | {cl}"
                s = runs[key]
                e = metric_array(s)[-1]
                table_[key] = {"status": s["status"], "message": s["message"],
                               "final_max_abs_e": e.tolist(),
                               "ratio_to_nominal": (e / np.maximum(ref, 1e-300)).tolist(),
                               "max_abs_e": s["metrics"]["max_abs_e"]}
        for cl in MISMATCH_CONTROLLERS:
            keys = [f"d={amp:g} | {case} | {cl}" for case in cs]
            table_[f"d={amp:g} | worst | {cl}"] = {
                "final_max_abs_e": np.max([table_[k]["final_max_abs_e"] for k in keys],
                                          axis=0).tolist(),
                "ratio_to_nominal": np.max([table_[k]["ratio_to_nominal"] for k in keys],
                                           axis=0).tolist()}
    return {"runs": table_, "engines": engine_counts(runs),
            "setting": {"iterations": base.iterations,
                        "groups": [[amp, list(cs)] for amp, cs in groups]}}


def render(tables: dict) -> tuple[list[str], list]:
    """The report lines and ``[(name, figure, caption)]``, from :func:`measure`'s tables."""
    runs, st = tables["runs"], tables["setting"]
    groups = st["groups"]
    setting = (
        f"Setting: the paper's experiment in `screw_angle` ({st['iterations']} iterations); "
        "the simulated plant's masses m1..m3, lengths l1, l2 and the screw's friction f "
        "(hence Lambda by eq. (4)) are scaled, the controller keeps the nominal values (for "
        "eq. (7) only psi13 = g r Lambda is model-based; computed torque and PD+ use the "
        "whole nominal M, C, G). Computed torque runs with the paper's gains (as "
        "accelerations: Kp = Kd = 10 gives a 3 rad/s loop) and with stiff gains (Kp = 1e4, "
        "Kd = 200: 100 rad/s, critically damped). The main table has no disturbance, so that "
        "the model error is all that differs from the nominal run; the paper's disturbance "
        f"(d_m ~ U[-1, 1], seed 0) is added for {len(groups[1][1])} of the plants below it.")
    L = opening(setting, tables["engines"])
    for amp, cs in groups:
        rows = []
        for cl in MISMATCH_CONTROLLERS:
            for case in cs:
                t = runs[f"d={amp:g} | {case} | {cl}"]
                rows.append([cl, case, status_text(t)] + [fmt(x) for x in t["final_max_abs_e"]]
                            + [fmt(x) for x in t["ratio_to_nominal"]])
        L.append("### " + ("No disturbance" if amp == 0 else "With the paper's disturbance"))
        L.append("")
        L.append(table(["controller", "plant", "status", "final max|e1| [rad]",
                        "final max|e2| [rad]", "final max|e3| [rad]", "x nominal j1",
                        "x nominal j2", "x nominal j3"], rows))
        L.append("")
        summ = [[cl] + [fmt(x) for x in runs[f"d={amp:g} | worst | {cl}"]["final_max_abs_e"]]
                + [fmt(x) for x in runs[f"d={amp:g} | worst | {cl}"]["ratio_to_nominal"]]
                for cl in MISMATCH_CONTROLLERS]
        L.append("Worst case over these plants (final iteration):")
        L.append("")
        L.append(table(["controller", "worst max|e1| [rad]", "worst max|e2| [rad]",
                        "worst max|e3| [rad]", "worst x nominal j1", "j2", "j3"], summ))
        L.append("")
    cases = groups[0][1]
    fig, axes = figure(1, 3, figsize=(14.0, 4.8), sharex=False)
    x = np.arange(len(cases))
    width = 0.8 / len(MISMATCH_CONTROLLERS)
    for k, cl in enumerate(MISMATCH_CONTROLLERS):
        vals = np.array([runs[f"d=0 | {case} | {cl}"]["final_max_abs_e"] for case in cases])
        for j in range(3):
            axes[0, j].bar(x + k * width, vals[:, j], width, label=cl)
    for j in range(3):
        axes[0, j].set_yscale("log")
        axes[0, j].set_xticks(x + 0.4 - width / 2, list(cases), rotation=60, fontsize=7)
        axes[0, j].set_title(f"final max |e_{j + 1}|")
        axes[0, j].grid(True, axis="y", which="both", alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    return L, [("mismatch_final_errors", fig, "final-iteration max |e_j| under each perturbed "
                "plant (no disturbance), every controller with the nominal model")]


__all__ = ["DESCRIPTION", "KEEP", "MISMATCH_CASES", "MISMATCH_CONTROLLERS", "TITLE", "measure",
           "plan", "render"]
