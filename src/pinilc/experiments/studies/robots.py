"""Study ``robots``: the paper's experiment transplanted to the UR5 and the Panda.

Each robot follows the paper's sinusoids mapped onto it (:class:`pinilc.sim.trajectories.motion.
SineTrajectory`: one sinusoid per joint inside the URDF's limits) for 10 iterations at
dt = 1 ms, with eq. (7) generalised (psi from the regressor of C q'_d + G), the full-dynamics
regressor ILC, PD+ and computed torque (the paper's Kp = Kd = 10 each), on the nominal plant and
on plants whose link masses and inertias are +-20 % off (every controller keeps the nominal
model), with and without the paper's disturbance d = d_m sin(t), d_m ~ U[-1, 1] on every joint.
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

TITLE = "Bring your own arm: the paper's experiment on the UR5 and the Panda"
DESCRIPTION = "eq. (7) generalised, regressor ILC, PD+, computed torque on UR5 / Panda"
KEEP = (-1,)

ROBOTS = ("ur5", "panda")
CONTROLLERS = {
    "eq. (7) generalised": dict(controller="adaptive_ilc"),
    "regressor ILC": dict(controller="regressor_ilc"),  # its default rate on a robot: 100 1/s
    "regressor ILC, rate 20": dict(controller="regressor_ilc", regressor_rate=20.0),
    "PD+": dict(controller="pd_plus"),
    "computed torque": dict(controller="computed_torque"),
}
PLANTS = {"nominal": {}, "masses +20 %": dict(plant_mass_scale=1.2),
          "masses -20 %": dict(plant_mass_scale=0.8)}
#: the target: max|e_j| falls at least this much from iteration 1 to the last
TARGET_RATIO = 5.0
#: a final error within this factor of the integration floor counts as "at the floor"
FLOOR_FACTOR = 3.0


def _base(quick: bool) -> Scenario:
    base = Scenario.paper().replace(iterations=10, dt=1e-3, output_rate=200.0)
    # quick: 2 s, not QUICK's 0.5 s -- the regressor ILC's gain normalisation averages Y_b' Y_b
    # over the trial, and half a second of the slow sinusoids leaves it near singular
    return base.replace(iterations=2, **dict(QUICK, duration=2.0)) if quick else base


def plan(quick: bool = False) -> dict[str, Scenario]:
    """robots x controllers x plants x {no disturbance, the paper's}."""
    base = _base(quick)
    plants = {"nominal": {}} if quick else PLANTS
    out = {}
    for r in ROBOTS:
        for amp in (0.0, 1.0):
            for pl, pch in plants.items():
                for i, (cl, cch) in enumerate(CONTROLLERS.items()):
                    out[f"{r} | d={amp:g} | {pl} | {cl}"] = base.replace(
                        name=f"robots-{r}-{amp:g}-{i}", robot=r, disturbance_amplitude=amp,
                        **pch, **cch)
    return out


def measure(runs: dict, quick: bool = False) -> dict:
    """Per run the first and last iteration's max|e_j|, their ratio, the floor and verdicts."""
    base = _base(quick)
    floors = {r: integration_floor(base.replace(robot=r)).tolist() for r in ROBOTS}
    table_ = {}
    for label, s in runs.items():
        r = label.split(" | ")[0]
        e = metric_array(s)
        first, last = e[0], e[-1]
        ratio = first / np.maximum(last, 1e-300)
        floor = np.asarray(floors[r])
        ok = s["status"] == "ok"
        table_[label] = {
            "status": s["status"], "message": s["message"], "engine": s["engine"],
            "max_abs_e": e.tolist(), "first": first.tolist(), "last": last.tolist(),
            "ratio": ratio.tolist(), "wall_time": s["wall_time"],
            "meets_target": bool(ok and np.all(ratio >= TARGET_RATIO)),
            "at_floor": (last <= FLOOR_FACTOR * floor).tolist(),
            "target_or_floor": bool(ok and np.all((ratio >= TARGET_RATIO)
                                                  | (last <= FLOOR_FACTOR * floor)))}
    claims = {}
    for r in ROBOTS:
        for cl in ("regressor ILC", "regressor ILC, rate 20", "eq. (7) generalised"):
            key = f"{r} | d=0 | nominal | {cl}"
            claims[f"{r}: {cl}, every joint falls >= {TARGET_RATIO:g}x"] = \
                table_[key]["meets_target"]
            claims[f"{r}: {cl}, every joint falls >= {TARGET_RATIO:g}x or ends within "
                   f"{FLOOR_FACTOR:g}x the floor"] = table_[key]["target_or_floor"]
        claims[f"{r}: every run bounded"] = all(
            t["status"] == "ok" for k, t in table_.items() if k.startswith(r + " |"))
    return {"runs": table_, "floors": floors, "claims": claims, "engines": engine_counts(runs),
            "setting": {"iterations": base.iterations, "dt": base.dt,
                        "duration": base.duration, "plants": list(
                            {k.split(" | ")[2] for k in runs}),
                        "target_ratio": TARGET_RATIO, "floor_factor": FLOOR_FACTOR}}


def render(tables: dict) -> tuple[list[str], list]:
    """The report lines and figures, from :func:`measure`'s tables only."""
    runs, st, claims = tables["runs"], tables["setting"], tables["claims"]
    setting = (
        f"Setting: {st['iterations']} iterations of {st['duration']:g} s at dt = "
        f"{st['dt']:g} s on the Pinocchio engine (ABA/CRBA of each robot's URDF from "
        "example-robot-data; the Panda's fingers locked). q_d: one sinusoid per joint inside "
        "the URDF's position and velocity limits (amplitude <= 0.5 rad, frequency <= 0.5 Hz, "
        "peak acceleration <= 10 rad/s^2). Gains: the paper's Kp = Kd = 10 and Gamma = 15 "
        "for every controller; the regressor ILC at its default rate on a robot, 100 1/s, and "
        "at 20 1/s (the paper arm's default). The plants 'masses +-20 %' "
        "scale every link's mass and inertia; the controllers keep the nominal model.")
    L = opening(setting, tables["engines"])
    L += ["The integration floor (dt/2 times the spread of q'_d, the error the semi-implicit "
          "Euler position update leaves for a velocity that tracks exactly) per joint: "]
    for r in ROBOTS:
        L.append(f"- {r}: " + ", ".join(fmt(x) for x in tables["floors"][r]) + " rad")
    L.append("")
    L.append("Verdicts (rules: every joint's max|e| falls at least "
             f"{st['target_ratio']:g}x from iteration 1 to the last; or ends within "
             f"{st['floor_factor']:g}x of the floor):")
    L.append("")
    L.append(table(["claim", "verdict"], [[k, verdict(v)] for k, v in claims.items()]))
    L.append("")
    for r in ROBOTS:
        L.append(f"### {r}")
        L.append("")
        rows = []
        for k, t in runs.items():
            if not k.startswith(r + " |"):
                continue
            _, d, pl, cl = k.split(" | ")
            rows.append([cl, pl, d, status_text(t),
                         " ".join(fmt(x, 2) for x in t["first"]),
                         " ".join(fmt(x, 2) for x in t["last"]),
                         " ".join(fmt(x, 2) for x in t["ratio"])])
        L.append(table(["controller", "plant", "disturbance", "status",
                        "iteration 1 max|e_j| [rad]", "last max|e_j| [rad]",
                        "ratio first / last"], rows))
        L.append("")
    fig, axes = figure(2, 2, figsize=(12.0, 8.0), sharex=False)
    for a, r in enumerate(ROBOTS):
        for b, d in enumerate(("d=0", "d=1")):
            ax = axes[a, b]
            for cl in CONTROLLERS:
                t = runs.get(f"{r} | {d} | nominal | {cl}")
                if t is None:
                    continue
                e = np.max(np.asarray(t["max_abs_e"]), axis=1)
                semilog(ax, np.arange(1, len(e) + 1), e, marker="o", label=cl)
            ax.axhline(max(tables["floors"][r]), color="k", lw=0.8, ls=":",
                       label="integration floor")
            iteration_axis(ax, st["iterations"])
            ax.set_title(f"{r}, {'no disturbance' if d == 'd=0' else 'the paper disturbance'}")
            ax.set_ylabel("max over joints of max |e_j| [rad]")
    axes[0, 0].legend(fontsize=7)
    return L, [("robots_convergence", fig, "max over joints of max |e_j| per iteration, nominal "
                "plant, UR5 (top) and Panda (bottom)")]


__all__ = ["CONTROLLERS", "DESCRIPTION", "KEEP", "PLANTS", "ROBOTS", "TITLE", "measure", "plan",
           "render"]
