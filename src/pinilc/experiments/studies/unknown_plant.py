"""Study ``unknown_plant``: the learning controller on plants its model does not describe.

The controller (:class:`pinilc.ServoController`, its nominal model only) runs at 1 kHz with a
one-sample computation delay (the implicit servo law) on an engine that is not pinilc's own
(MuJoCo, and Drake where ``pydrake`` is installed), against plants that differ from its model
one factor at a time (masses x0.7 and x1.3; joint damping 0.2 and 1 N m s/rad; Coulomb
friction 0.1 and 0.5 N m; a 1 kg and a 2 kg payload at the last link) and in two
combinations, plus the nominal plant (plant = the controller's model) as the reference. Every
law of the table runs on MuJoCo; the study's law (eq. (7) with the learned feedforward,
:mod:`pinilc.control.feedforward`, and theta Q-filtered at :data:`Q_THETA`), the same without
the Q-filter and eq. (7) alone run on Drake too, and the study's law also for 100 trials on
the nominal plant and the heaviest combination.

The rule (per joint): trial 20 ends at <= 0.05x trial 1's max|e_j|, or within 3x what the same
law reaches in 20 trials on the nominal plant with the same rate, delay and engine; over the
long runs no joint's max|e_j| exceeds 1.5x its trial-20 value afterwards.
"""

from __future__ import annotations

import importlib.util

import numpy as np

from pinilc.experiments.studies.drawing import (
    figure,
    iteration_axis,
    opening,
    semilog,
)
from pinilc.experiments.studies.running import engine_counts, metric_array
from pinilc.markdown import fmt, table, verdict
from pinilc.sim.scenario import Scenario

TITLE = "Learning what the model does not know: unknown masses, friction, damping and payloads"
DESCRIPTION = "1 kHz, one-sample delay, on MuJoCo and Drake: plants the model does not describe"
KEEP = (-1,)

#: the robots (and the paper's arm in two joint-1 coordinates)
CASES = {"ur5": dict(robot="ur5"), "panda": dict(robot="panda"),
         "paper direct": dict(coordinate="direct"),
         "paper nut_position": dict(coordinate="nut_position")}
#: the unknown plants, one factor at a time, and two combinations
PLANTS = {
    "nominal": {},
    "masses x0.7": dict(plant_mass_scale=[0.7]),
    "masses x1.3": dict(plant_mass_scale=[1.3]),
    "damping 0.2": dict(plant_damping=[0.2]),
    "damping 1": dict(plant_damping=[1.0]),
    "Coulomb 0.1": dict(plant_coulomb=[0.1]),
    "Coulomb 0.5": dict(plant_coulomb=[0.5]),
    "payload 1 kg": dict(plant_payload_mass=1.0),
    "payload 2 kg": dict(plant_payload_mass=2.0),
    "combination A": dict(plant_mass_scale=[0.8], plant_damping=[0.3], plant_coulomb=[0.2],
                          plant_payload_mass=1.0),
    "combination B": dict(plant_mass_scale=[1.25], plant_damping=[0.8], plant_coulomb=[0.4],
                          plant_payload_mass=2.0),
}
#: the zero-phase Q-filter on eq. (7)'s theta of the first law [Hz] (``q_filter_cutoff``):
#: without it the paper's arm's joint 2 rises to 1.6-1.7x its trial-20 error by trial 50 (eq.
#: (7)'s own non-monotone convergence); at 100 Hz the rise is <= 1.12x and the floor lower,
#: and the URDF robots' errors do not change measurably (docs/studies.md, finding 12)
Q_THETA = 100.0
#: the laws: name -> scenario keys (the first is the study's law: the learned feedforward, the
#: package's default on a URDF robot under sampled control, with Q_THETA)
LAWS = {
    "eq. (7) + learned feedforward, Q 100 Hz": dict(controller="adaptive_ilc",
                                                    learned_feedforward="model",
                                                    q_filter_cutoff=Q_THETA),
    "eq. (7) + learned feedforward": dict(controller="adaptive_ilc",
                                          learned_feedforward="model"),
    "eq. (7)": dict(controller="adaptive_ilc", learned_feedforward="off"),
    "regressor ILC + learned feedforward": dict(controller="regressor_ilc",
                                                learned_feedforward="model"),
    "PD+ + learned feedforward": dict(controller="pd_plus", learned_feedforward="model"),
    "PD+": dict(controller="pd_plus", learned_feedforward="off"),
}
DEFAULT_LAW = next(iter(LAWS))
#: the laws that also run on Drake
DRAKE_LAWS = (DEFAULT_LAW, "eq. (7) + learned feedforward", "eq. (7)")
TRIALS = 20
LONG_TRIALS = 100
LONG_PLANTS = ("nominal", "combination B")
#: trial 20 at most this fraction of trial 1 ...
RATIO = 0.05
#: ... or within this factor of the nominal plant's trial 20
NOMINAL_FACTOR = 3.0
#: over the long runs, no joint above this factor of its trial-20 value
LONG_FACTOR = 1.5


def engines() -> tuple[str, ...]:
    """The plants' engines available here: MuJoCo, and Drake with pydrake installed."""
    out = ["mujoco"]
    if importlib.util.find_spec("pydrake") is not None:
        out.append("drake")
    return tuple(out)


def _base(quick: bool) -> Scenario:
    base = Scenario.paper().replace(iterations=TRIALS, dt=1e-4, duration=1.0,
                                    output_rate=100.0, control_rate=1000.0,
                                    servo_law="implicit", control_delay=1,
                                    disturbance_amplitude=0.0)
    return base.replace(iterations=3, duration=0.5) if quick else base


def _scenario(base, case, plant, law, engine, iterations=None):
    sc = base.replace(plant=engine, **CASES[case], **LAWS[law], **PLANTS[plant])
    return sc if iterations is None else sc.replace(iterations=iterations)


def plan(quick: bool = False) -> dict[str, Scenario]:
    """case | plant | law | engine -> scenario; the long runs' labels end in ``| long``."""
    base = _base(quick)
    out = {}
    cases = ("ur5", "paper direct") if quick else tuple(CASES)
    plants = ("nominal", "combination B") if quick else tuple(PLANTS)
    laws = (DEFAULT_LAW, "eq. (7)") if quick else tuple(LAWS)
    for engine in (engines()[:1] if quick else engines()):
        for case in cases:
            for plant in plants:
                for law in laws:
                    if engine == "drake" and law not in DRAKE_LAWS:
                        continue
                    out[f"{case} | {plant} | {law} | {engine}"] = _scenario(
                        base, case, plant, law, engine)
    if not quick:
        for case in cases:
            for plant in LONG_PLANTS:
                out[f"{case} | {plant} | {DEFAULT_LAW} | mujoco | long"] = _scenario(
                    base, case, plant, DEFAULT_LAW, "mujoco", LONG_TRIALS)
    return out


def measure(runs: dict, quick: bool = False) -> dict:
    """Per run trial 1's and trial 20's max|e_j| (the last trial in quick mode), the nominal
    plant's, the verdict; per long run the largest max|e_j| after trial 20 over trial 20's."""
    base = _base(quick)
    k = base.iterations - 1
    table_ = {}
    for label, s in runs.items():
        if label.endswith("| long"):
            continue
        case, plant, law, engine = label.split(" | ")
        e = metric_array(s)
        ok = s["status"] == "ok" and len(e) > k
        table_[label] = {"status": s["status"], "message": s["message"],
                         "engine": s["engine"], "max_abs_e": e.tolist(),
                         "first": e[0].tolist(), "last": e[min(k, len(e) - 1)].tolist(),
                         "ok": ok}
    for label, t in table_.items():
        case, plant, law, engine = label.split(" | ")
        ref = table_.get(f"{case} | nominal | {law} | {engine}")
        first, last = np.asarray(t["first"]), np.asarray(t["last"])
        nominal = np.asarray(ref["last"]) if ref and ref["ok"] else np.full_like(last, np.nan)
        rule = (last <= RATIO * first) | (last <= NOMINAL_FACTOR * nominal)
        t["nominal"] = nominal.tolist()
        t["meets_rule"] = bool(t["ok"] and np.all(rule))
    long = {}
    for label, s in runs.items():
        if not label.endswith("| long"):
            continue
        e = metric_array(s)
        ok = s["status"] == "ok" and len(e) == LONG_TRIALS
        at20 = e[TRIALS - 1] if len(e) >= TRIALS else np.full(e.shape[1], np.nan)
        worst = (e[TRIALS:].max(axis=0) / np.maximum(at20, 1e-300)) if ok else \
            np.full(e.shape[1], np.nan)
        long[label.rsplit(" | ", 1)[0]] = {
            "status": s["status"], "message": s["message"], "max_abs_e": e.tolist(),
            "at_20": at20.tolist(), "worst_after_20": worst.tolist(),
            "meets_rule": bool(ok and np.all(worst <= LONG_FACTOR))}
    default = [t["meets_rule"] for k_, t in table_.items() if f"| {DEFAULT_LAW} |" in k_]
    claims = {f"{k_}: the rule holds": t["meets_rule"] for k_, t in table_.items()}
    claims.update({f"{k_} over {LONG_TRIALS} trials: bounded": v["meets_rule"]
                   for k_, v in long.items()})
    return {"runs": table_, "long": long, "claims": claims, "engines": engine_counts(runs),
            "default_law_holds": bool(default and all(default)),
            "setting": {"iterations": base.iterations, "dt": base.dt,
                        "duration": base.duration, "control_rate": base.control_rate,
                        "delay": base.control_delay, "ratio": RATIO,
                        "nominal_factor": NOMINAL_FACTOR, "long_factor": LONG_FACTOR,
                        "trial": k + 1, "engines_here": list(engines())}}


def render(tables: dict) -> tuple[list[str], list]:
    """The report lines and figures, from :func:`measure`'s tables only."""
    st, runs = tables["setting"], tables["runs"]
    setting = (
        f"Setting: {st['iterations']} trials of {st['duration']:g} s, the controller at "
        f"{st['control_rate']:g} Hz with a {st['delay']}-sample delay (implicit servo law), "
        f"no disturbance; plants stepped at dt = {st['dt']:g} s by "
        f"{' and '.join(st['engines_here'])} (pinilc.ServoController in an outer loop; the "
        "controller knows only its nominal model). The unknown plant's keys: "
        "plant_mass_scale, plant_damping, plant_coulomb, plant_payload_mass.")
    L = opening(setting, tables["engines"])
    L += [f"Rule per joint: trial {st['trial']} ends at <= {st['ratio']:g}x trial 1's max|e_j|, "
          f"or within {st['nominal_factor']:g}x what the same law reaches on the nominal plant "
          "(plant = the model) at the same rate, delay and engine.", ""]
    rows = []
    for k_, t in runs.items():
        case, plant, law, engine = k_.split(" | ")
        rows.append([case, plant, law, engine, t["status"],
                     " ".join(fmt(x, 2) for x in t["first"]),
                     " ".join(fmt(x, 2) for x in t["last"]),
                     " ".join(fmt(x, 2) for x in t["nominal"]), verdict(t["meets_rule"])])
    L.append(table(["case", "plant", "law", "engine", "status", "trial 1 max|e_j|",
                    f"trial {st['trial']} max|e_j|", "nominal plant", "rule"], rows))
    L.append("")
    if tables["long"]:
        L.append(f"Long runs of the study's law, {DEFAULT_LAW} ({LONG_TRIALS} trials): "
                 f"the largest max|e_j| after trial {TRIALS} over its trial-{TRIALS} value "
                 f"(rule: <= {st['long_factor']:g}).")
        L.append("")
        L.append(table(["run", "status", "worst / trial 20, per joint", "rule"],
                       [[k_, v["status"], " ".join(fmt(x, 3) for x in v["worst_after_20"]),
                         verdict(v["meets_rule"])] for k_, v in tables["long"].items()]))
        L.append("")
    cases = sorted({k_.split(" | ")[0] for k_ in runs})
    fig, axes = figure(1, len(cases), figsize=(3.4 * len(cases), 3.6), sharex=False)
    axes = np.atleast_1d(axes).ravel()
    for ax, case in zip(axes, cases):
        n_it = 1
        for k_, t in runs.items():
            c, plant, law, engine = k_.split(" | ")
            if c != case or engine != "mujoco" or law not in DRAKE_LAWS:
                continue
            e = np.asarray(t["max_abs_e"])
            if e.size == 0:
                continue
            n_it = max(n_it, len(e))
            semilog(ax, np.arange(1, len(e) + 1), e.max(axis=1),
                    ls="-" if law == DEFAULT_LAW else ":", marker=".",
                    label=f"{plant}, {law}" if plant in ("nominal", "combination B") else None)
        iteration_axis(ax, n_it)
        ax.set_title(case, fontsize=8)
    axes[0].set_ylabel("max over joints of max |e_j|")
    axes[0].legend(fontsize=5)
    return L, [("unknown_plant_convergence", fig, "the largest joint error per trial on MuJoCo, "
                "the study's law (solid), the same without the Q-filter and eq. (7) alone "
                "(dotted), every unknown plant")]


__all__ = ["CASES", "DEFAULT_LAW", "DESCRIPTION", "KEEP", "LAWS", "PLANTS", "TITLE",
           "engines", "measure", "plan", "render"]
