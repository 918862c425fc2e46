"""Study ``mujoco``: the learning controller on a plant pinilc did not write.

The same experiments run twice: on pinilc's own plant (the simulator's sampled regime) and on
MuJoCo (``plant = "mujoco"``: :class:`pinilc.sim.runtime.controller.ServoController` in an outer
loop over ``mj_step``, :mod:`pinilc.sim.plants.mujoco_plant`), with the same controller, settings,
disturbance draws and nominal model. The paper's arm in its three joint-1 coordinates (eq. (7) with
the implicit servo law at 2 kHz), and the UR5 and the Panda (eq. (7) generalised at 1 kHz), nominal
and with +-20 % link masses (the controller keeps the nominal model).
"""

from __future__ import annotations

import numpy as np

from pinilc.experiments.studies.drawing import (
    figure,
    iteration_axis,
    opening,
    semilog,
    status_text,
)
from pinilc.experiments.studies.running import QUICK, engine_counts, integration_floor, metric_array
from pinilc.markdown import fmt, table, verdict
from pinilc.sim.scenario import Scenario

TITLE = "The learning controller on MuJoCo: the built-in plant and a plant nobody here wrote"
DESCRIPTION = "ServoController on MuJoCo vs the built-in plant: paper arm, UR5, Panda, +-20 %"
KEEP = (-1,)

COORDINATES = ("screw_angle", "nut_position", "direct")
ROBOTS = ("ur5", "panda")
PLANTS = ("builtin", "mujoco")
MASSES = {"nominal": {}, "masses +20 %": dict(plant_mass_scale=1.2),
          "masses -20 %": dict(plant_mass_scale=0.8)}
#: max|e_j| falls at least this much from iteration 1 to the last ...
TARGET_RATIO = 5.0
#: ... or ends within this factor of the integration floor
FLOOR_FACTOR = 3.0


def _paper_base(quick: bool) -> Scenario:
    base = Scenario.paper().replace(iterations=10, control_rate=2000.0, servo_law="implicit",
                                    disturbance_amplitude=0.0)
    return base.replace(**dict(QUICK, iterations=2, dt=1e-4, duration=0.3)) if quick else base


def _robot_base(quick: bool) -> Scenario:
    base = Scenario.paper().replace(iterations=10, dt=1e-3, output_rate=200.0,
                                    control_rate=1000.0, servo_law="implicit",
                                    disturbance_amplitude=0.0)
    return base.replace(iterations=2, duration=0.5) if quick else base


def plan(quick: bool = False) -> dict[str, Scenario]:
    """(the paper's arm x coordinates | the robots x masses) x plants."""
    out = {}
    pb = _paper_base(quick)
    for c in (("screw_angle", "direct") if quick else COORDINATES):
        for p in PLANTS:
            out[f"paper {c} | nominal | {p}"] = pb.replace(name=f"mujoco-paper-{c}-{p}",
                                                          coordinate=c, plant=p)
    rb = _robot_base(quick)
    masses = {"nominal": {}} if quick else MASSES
    for r in (ROBOTS[:1] if quick else ROBOTS):
        for m, ch in masses.items():
            for p in PLANTS:
                out[f"{r} | {m} | {p}"] = rb.replace(
                    name=f"mujoco-{r}-{len(out)}", robot=r, plant=p, **ch)
    return out


def measure(runs: dict, quick: bool = False) -> dict:
    """Per run the first and last iteration's max|e_j|, ratio, floor, verdict; per case the
    MuJoCo / built-in ratio of the last iteration's errors."""
    floors = {"paper": integration_floor(_paper_base(quick)).tolist()}
    for r in {k.split(" | ")[0] for k in runs} & set(ROBOTS):
        floors[r] = integration_floor(_robot_base(quick).replace(robot=r)).tolist()
    table_ = {}
    for label, s in runs.items():
        case, masses, plant = label.split(" | ")
        robot = case.split()[0]
        joints = [1, 2] if robot == "paper" else None
        e = metric_array(s)
        ok = s["status"] == "ok"
        first, last = e[0], e[-1]
        ratio = first / np.maximum(last, 1e-300)
        floor = np.asarray(floors[robot])
        sel = slice(None) if joints is None else joints
        rule = (ratio >= TARGET_RATIO) | (last <= FLOOR_FACTOR * floor)
        table_[label] = {
            "status": s["status"], "message": s["message"], "engine": s["engine"],
            "max_abs_e": e.tolist(), "first": first.tolist(), "last": last.tolist(),
            "ratio": ratio.tolist(), "wall_time": s["wall_time"],
            "joints": "2-3" if joints else "all",
            "meets_rule": bool(ok and np.all(rule[sel]))}
    compare = {}
    for label, t in table_.items():
        if label.endswith("| mujoco"):
            ref = table_.get(label.replace("| mujoco", "| builtin"))
            if ref and t["status"] == "ok" and ref["status"] == "ok":
                compare[label.rsplit(" | ", 1)[0]] = (
                    np.asarray(t["last"]) / np.maximum(np.asarray(ref["last"]), 1e-300)).tolist()
    claims = {f"{k}: the rule holds": v["meets_rule"] for k, v in table_.items()}
    return {"runs": table_, "floors": floors, "compare": compare, "claims": claims,
            "engines": engine_counts(runs),
            "setting": {"paper": {"iterations": _paper_base(quick).iterations,
                                  "dt": _paper_base(quick).dt,
                                  "duration": _paper_base(quick).duration},
                        "robots": {"iterations": _robot_base(quick).iterations,
                                   "dt": _robot_base(quick).dt,
                                   "duration": _robot_base(quick).duration},
                        "target_ratio": TARGET_RATIO, "floor_factor": FLOOR_FACTOR}}


def render(tables: dict) -> tuple[list[str], list]:
    """The report lines and figures, from :func:`measure`'s tables only."""
    runs, st = tables["runs"], tables["setting"]
    ps, rs = st["paper"], st["robots"]
    setting = (
        f"Setting: the paper's arm, {ps['iterations']} iterations of {ps['duration']:g} s at "
        f"dt = {ps['dt']:g} s, eq. (7) with the implicit servo law at 2 kHz, no disturbance; "
        f"the UR5 and the Panda, {rs['iterations']} iterations of {rs['duration']:g} s at "
        f"dt = {rs['dt']:g} s, eq. (7) generalised at 1 kHz. 'builtin' is pinilc's plant "
        "(the simulator's sampled regime); 'mujoco' the same controller "
        "(pinilc.ServoController, its nominal model only) in an outer loop over MuJoCo's "
        "mj_step (implicitfast at the same dt; MuJoCo's own rigid-body dynamics from the "
        "URDF; the screw's Lambda as a force and MuJoCo friction on the nut).")
    L = opening(setting, tables["engines"])
    L += ["Rule: max|e_j| falls at least "
          f"{st['target_ratio']:g}x from iteration 1 to the last, or ends within "
          f"{st['floor_factor']:g}x of the integration floor (dt/2 times the spread of q'_d); "
          "joints 2-3 for the paper's arm (joint 1 is held by the sliding term, not learnt), "
          "every joint for the robots.", ""]
    rows = []
    for k, t in runs.items():
        case, masses, plant = k.split(" | ")
        rows.append([case, masses, plant, status_text(t),
                     " ".join(fmt(x, 2) for x in t["first"]),
                     " ".join(fmt(x, 2) for x in t["last"]),
                     " ".join(fmt(x, 2) for x in t["ratio"]), verdict(t["meets_rule"])])
    L.append(table(["case", "plant masses", "plant", "status", "iteration 1 max|e_j|",
                    "last max|e_j|", "ratio", "rule"], rows))
    L.append("")
    L.append("Last iteration's max|e_j| on MuJoCo divided by the built-in plant's:")
    L.append("")
    L.append(table(["case", "MuJoCo / built-in, per joint"],
                   [[k, " ".join(fmt(x, 3) for x in v)] for k, v in tables["compare"].items()]))
    L.append("")
    cases = sorted({k.rsplit(" | ", 1)[0] for k in runs if "| nominal |" in k})
    fig, axes = figure(1, len(cases), figsize=(3.2 * len(cases), 3.6), sharex=False)
    axes = np.atleast_1d(axes).ravel()
    for ax, case in zip(axes, cases):
        for plant, ls in (("builtin", "-"), ("mujoco", "--")):
            t = runs.get(f"{case} | {plant}")
            if t is None:
                continue
            e = np.asarray(t["max_abs_e"])
            for j in range(e.shape[1]):
                semilog(ax, np.arange(1, len(e) + 1), e[:, j], ls=ls, marker=".",
                        label=f"{plant} q{j + 1}" if j < 3 else None)
        iteration_axis(ax, len(np.asarray(runs[f"{case} | builtin"]["max_abs_e"])))
        ax.set_title(case.replace(" | ", ", "), fontsize=8)
    axes[0].set_ylabel("max |e_j| (coordinate units)")
    axes[0].legend(fontsize=6)
    return L, [("mujoco_convergence", fig, "max |e_j| per iteration on the built-in plant "
                "(solid) and on MuJoCo (dashed), nominal masses")]


__all__ = ["COORDINATES", "DESCRIPTION", "KEEP", "MASSES", "PLANTS", "ROBOTS", "TITLE",
           "measure", "plan", "render"]
