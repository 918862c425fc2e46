"""Study ``actuator``: rotor inertia, torque limits and a sampled-data
controller at 1-10 kHz with zero-order hold: which of the paper's gains survive."""

from __future__ import annotations

import numpy as np

from pinilc.experiments.studies.drawing import engines_line, figure, semilog, status_text
from pinilc.experiments.studies.running import QUICK, engine_counts, metric_array
from pinilc.markdown import fmt, table
from pinilc.sim.scenario import COORDINATES, Scenario
from pinilc.sim.trial import evaluate_law

TITLE = "Actuator realism: rotor inertia, torque limits, sampling"
DESCRIPTION = "rotor inertia, torque limits, 1-10 kHz sampled controller"
KEEP = (-1,)

#: rotor inertias [kg m^2] of the actuator study (typical 100 W - 1 kW servo motors)
ROTOR_INERTIAS = (0.0, 1e-5, 3e-5, 1e-4)
#: torque limits as multiples of the need max_t |u_ID(q_d)| + disturbance amplitude
LIMIT_FACTORS = (2.0, 1.5, 1.2, 1.0)
#: control rates [Hz] of the sampled-data controller
CONTROL_RATES = (10000.0, 5000.0, 2000.0, 1000.0)
#: plant step under a sampled controller [s] (divides every period of CONTROL_RATES)
SAMPLED_DT = 2e-5
#: reduced gains tried with the sampled controller: Gamma_1..4 / 10 (the current-iteration
#: term psi Gamma psi^T sets the joints-2-3 rate bound); Kp, Kd and gamma_5 as in the paper
REDUCED_GAINS = dict(gamma=(1.5, 1.5, 1.5, 1.5, 15.0))
REDUCED_LABEL = "Gamma_1..4 = 1.5"


def torque_need(scenario: Scenario) -> np.ndarray:
    """max_t |u| of inverse dynamics along the desired motion plus the disturbance amplitude,
    per joint, in the coordinate's command units (the smallest limit that can track)."""
    from pinilc.sim.simulate import build_plant
    from pinilc.sim.trajectories.motion import PaperTrajectory

    plant = build_plant(scenario)
    tr = PaperTrajectory()
    t = np.linspace(0.0, scenario.duration, 2001)
    q, v, a = tr.position(t), tr.velocity(t), tr.acceleration(t)
    U = np.array([plant.inverse_dynamics(q[k], v[k], a[k]) for k in range(t.size)])
    return np.abs(U).max(axis=0) + scenario.disturbance_amplitude


def sampled_gain_bound(scenario: Scenario) -> dict:
    """The largest eigenvalue of M^-1 K(t) along the desired motion, K the paper's
    current-iteration velocity gain Kd + psi Gamma psi^T of eq. (7) -- the explicit (sampled,
    zero-order hold) velocity loop needs T lambda_max < 2, i.e. a rate above lambda_max / 2.

    Returns ``{"lambda_max_joint1", "lambda_max_joints23", "min_rate_joint1",
    "min_rate_joints23"}`` [1/s, Hz] (rates from the linear part only; the switching term
    theta_5 sgn(e') adds chattering of amplitude ~ theta_5 T / m_jj on top).
    """
    from pinilc.control import make_controller
    from pinilc.sim.simulate import build_plant
    from pinilc.sim.trajectories.motion import PaperTrajectory

    plant = build_plant(scenario)
    ctrl = make_controller(scenario.replace(controller="adaptive_ilc", adaptation="plain"),
                           plant)
    tr = PaperTrajectory()
    t = np.linspace(0.0, scenario.duration, 801)
    q, v = tr.position(t), tr.velocity(t)
    lam1, lam23 = 0.0, 0.0
    ctrl.begin_experiment(1, 1)
    zero = np.zeros(3)
    for k in range(t.size):
        lam = plant.lam(float(v[k, 0]))
        M = plant.mass_matrix(q[k], lam=lam)
        # K of the law itself (eq. (7) in affine-plus-sign form), theta_{i-1} = 0
        K = evaluate_law(ctrl, plant, 0, q[k], v[k], zero, zero, zero, zero, zero)["K"]
        lam1 = max(lam1, K[0, 0] / M[0, 0])
        ev = np.linalg.eigvals(np.linalg.solve(M[1:, 1:], K[1:, 1:]))
        lam23 = max(lam23, float(np.max(np.abs(ev))))
    return {"lambda_max_joint1": lam1, "lambda_max_joints23": lam23,
            "min_rate_joint1": lam1 / 2.0, "min_rate_joints23": lam23 / 2.0}


def _setting(quick: bool):
    base = Scenario.paper()
    if quick:
        return (base.replace(iterations=2, **QUICK), (0.0, 3e-5), (2.0, 1.0),
                (10000.0, 5000.0), 1e-4)
    return base, ROTOR_INERTIAS, LIMIT_FACTORS, CONTROL_RATES, SAMPLED_DT


def plan(quick: bool = False) -> dict[str, Scenario]:
    """Rotor inertias, torque limits (multiples of :func:`torque_need`) and control rates with
    the paper's and the reduced gains."""
    base, rotors, factors, rates, sdt = _setting(quick)
    scen = {}
    for c in ("screw_angle", "nut_position"):
        for J in rotors:
            scen[f"rotor | {c} | J={J:g}"] = base.replace(name=f"rotor-{c}-{J:g}", coordinate=c,
                                                          rotor_inertia=J)
    need = {c: torque_need(base.replace(coordinate=c)) for c in ("screw_angle", "direct")}
    for c in ("screw_angle", "direct"):
        for f in factors:
            scen[f"limit | {c} | {f:g}x need"] = base.replace(
                name=f"limit-{c}-{f:g}", coordinate=c, torque_limit=tuple(f * need[c]))
    sbase = base.replace(dt=sdt, output_rate=1000.0 if not quick else 200.0)
    for c in COORDINATES:
        for r in rates:
            scen[f"sampled | {c} | {r / 1000:g} kHz"] = sbase.replace(
                name=f"sampled-{c}-{r:g}", coordinate=c, control_rate=r)
            scen[f"sampled | {c} | {r / 1000:g} kHz | {REDUCED_LABEL}"] = sbase.replace(
                name=f"sampled-{c}-{r:g}-reduced", coordinate=c, control_rate=r,
                **REDUCED_GAINS)
        scen[f"sampled | {c} | continuous"] = sbase.replace(name=f"sampled-{c}-cont",
                                                            coordinate=c)
    return scen


def measure(runs: dict, quick: bool = False) -> dict:
    """Per run the final errors (and limits, peaks, theta_5); the need, the sampled gain bounds,
    m11 and the rates at which each gain set survives."""
    base, rotors, factors, rates, sdt = _setting(quick)
    need = {c: torque_need(base.replace(coordinate=c)) for c in ("screw_angle", "direct")}
    table_: dict = {"need": {c: v.tolist() for c, v in need.items()}}
    for label, s in runs.items():
        e = metric_array(s)
        t = {"status": s["status"], "message": s["message"], "final_max_abs_e": e[-1].tolist()}
        if label.startswith("limit"):
            t["limit"] = s["scenario"]["torque_limit"]
        if label.startswith("sampled"):
            t["iterations_done"] = len(e)
        t["max_abs_e"] = s["metrics"]["max_abs_e"]
        table_[label] = t
    table_["gain_bounds"] = {c: sampled_gain_bound(base.replace(coordinate=c))
                             for c in COORDINATES}
    for suffix in ("", f" | {REDUCED_LABEL}"):
        surv = []
        for c in COORDINATES:
            ok = [r for r in rates
                  if runs[f"sampled | {c} | {r / 1000:g} kHz{suffix}"]["status"] == "ok"]
            surv.append(f"`{c}`: " + (", ".join(f"{r / 1000:g} kHz" for r in ok) if ok
                                      else "none"))
        table_["survivors" + (" reduced" if suffix else "")] = surv
    # not in the table above: what the report's rows and text need besides
    extra = {label: {"peak_tau_last": s["peak_tau"][-1],
                     "theta5_max_last": (s["theta"]["abs_max"][-1][4] if s.get("theta")
                                         else None)}
             for label, s in runs.items()}
    return {"runs": table_, "engines": engine_counts(runs), "per_run": extra,
            "setting": {"sampled_dt": sdt, "rates": list(rates),
                        "r_tan_lead": base.radius * base.screw().tan_lead,
                        "m11": {c: _m11(base, c) for c in ("screw_angle", "nut_position")}}}


def render(tables: dict) -> tuple[list[str], list]:
    """The report lines and ``[(name, figure, caption)]``, from :func:`measure`'s tables."""
    runs, extra, st = tables["runs"], tables["per_run"], tables["setting"]
    need, rates = runs["need"], st["rates"]
    L = [engines_line(tables["engines"]), ""]
    L += ["### Rotor inertia on joint 1", ""]
    L.append("The motor drives rotor and screw: T + d = J phi'' + r Lambda F (eq. (3) applies "
             "to the torque that reaches the screw), F = M (x'' + g). With x = phi r tan(delta) "
             "this adds J to m11 = M r^2 Lambda tan(delta) in `screw_angle` (phi is the "
             "coordinate) and J / (r tan(delta)) to m11 = M r Lambda in `nut_position`; `direct` "
             "has no motor. For the paper's screw r tan(delta) = "
             f"{st['r_tan_lead']:.4g} m/rad, m11 = "
             f"{st['m11']['screw_angle']:.3g} kg m^2 (screw_angle, Lambda_u), "
             f"{st['m11']['nut_position']:.3g} kg m (nut_position). The controllers do not know "
             "J.")
    L.append("")
    rows = [label.split(" | ")[1:] + [status_text(t)] + [fmt(x) for x in t["final_max_abs_e"]]
            for label, t in runs.items() if label.startswith("rotor")]
    L.append(table(["coordinate", "J [kg m^2]", "status", "final max|e1|", "final max|e2|",
                    "final max|e3|"], rows))
    L.append("")
    L += ["### Torque limits", ""]
    L.append("Limits per joint as multiples of the need: max_t |u| of the inverse dynamics "
             "along the desired motion plus the disturbance amplitude (screw_angle: "
             + ", ".join(fmt(x) for x in need["screw_angle"]) + " N m; direct: "
             + ", ".join(fmt(x) for x in need["direct"]) + " N, N m, N m). A saturated "
             "command is applied as an explicit constant for its step.")
    L.append("")
    rows = [label.split(" | ")[1:] + [", ".join(fmt(x) for x in t["limit"]), status_text(t)]
            + [fmt(x) for x in t["final_max_abs_e"]]
            + [fmt(x) for x in extra[label]["peak_tau_last"]]
            for label, t in runs.items() if label.startswith("limit")]
    L.append(table(["coordinate", "limit", "limit values", "status", "final max|e1|",
                    "final max|e2|", "final max|e3|", "peak |u1|", "peak |u2|", "peak |u3|"],
                   rows))
    L.append("")
    L += ["### Sampled-data controller (zero-order hold)", ""]
    L.append(f"Plant step dt = {st['sampled_dt']:g} s; the law is evaluated from the measured "
             "e, e' every 1/f_c and held. The paper's gains act explicitly at each sample, so the "
             "velocity loop needs f_c > lambda_max(M^-1 K) / 2 with K = Kd + psi Gamma psi^T the "
             "current-iteration gain of eq. (7) (its linear part, along the desired motion):")
    L.append("")
    L.append(table(["coordinate", "lambda_max joint 1 [1/s]", "min rate joint 1 [Hz]",
                    "lambda_max joints 2-3 [1/s]", "min rate joints 2-3 [Hz]"],
                   [[c, fmt(b["lambda_max_joint1"]), fmt(b["min_rate_joint1"]),
                     fmt(b["lambda_max_joints23"]), fmt(b["min_rate_joints23"])]
                    for c, b in runs["gain_bounds"].items()]))
    L.append("")
    rows = []
    for label, t in runs.items():
        if not label.startswith("sampled"):
            continue
        parts = label.split(" | ")[1:]
        parts = parts + ["paper"] if len(parts) == 2 else parts
        rows.append(parts + [status_text(t), t["iterations_done"]]
                    + [fmt(x) for x in t["final_max_abs_e"]]
                    + [fmt(extra[label]["theta5_max_last"])])
    L.append(table(["coordinate", "control rate", "gains", "status", "iterations done",
                    "final max|e1|", "final max|e2|", "final max|e3|", "max theta_5"], rows))
    L.append("")
    for key, what, verb in (("survivors", "The paper's gains (Kp = Kd = 10, Gamma = 15 I5)",
                             "survive"),
                            ("survivors reduced", f"With {REDUCED_LABEL} (Kp, Kd, gamma_5 as "
                                                  "in the paper) the law", "survives")):
        L.append(f"{what} {verb} (every iteration ok) at: " + "; ".join(runs[key]) + ".")
        L.append("")
    fig, axes = figure(1, 3, figsize=(14.0, 4.2), sharex=False)
    for ci, c in enumerate(COORDINATES):
        ax = axes[0, ci]
        for j in range(3):
            vals = [(runs[f"sampled | {c} | {r / 1000:g} kHz"]["final_max_abs_e"][j]
                     if runs[f"sampled | {c} | {r / 1000:g} kHz"]["status"] == "ok" else np.nan)
                    for r in rates]
            semilog(ax, [r / 1000 for r in rates], vals, marker="o", label=f"joint {j + 1}")
            cont = runs[f"sampled | {c} | continuous"]["final_max_abs_e"][j]
            ax.axhline(cont, ls=":", color=f"C{j}", lw=0.8)
        ax.set_xlabel("control rate [kHz]")
        ax.set_title(f"{c}: final max |e_j| (dotted: continuous law)", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    return L, [("actuator_sampled", fig, "sampled-data controller: final max |e_j| against the "
                "control rate (missing points diverged)")]


def _m11(sc: Scenario, coordinate: str) -> float:
    from pinilc.sim.simulate import build_plant

    p = build_plant(sc.replace(coordinate=coordinate))
    return p.joint1_mass(p.lambda_up)


__all__ = ["CONTROL_RATES", "DESCRIPTION", "KEEP", "LIMIT_FACTORS", "REDUCED_GAINS",
           "REDUCED_LABEL", "ROTOR_INERTIAS", "SAMPLED_DT", "TITLE", "measure", "plan", "render",
           "sampled_gain_bound", "torque_need"]
