"""Study ``long_run``: >= 50 iterations of eq. (7) in each joint-1 coordinate,
with and without the disturbance, plus the tanh boundary layer and a sampled controller; the
mechanism read from the logged theta."""

from __future__ import annotations

import numpy as np

from pinilc.experiments.studies.drawing import (
    figure,
    iteration_axis,
    opening,
    pick_iterations,
    semilog,
    status_text,
)
from pinilc.experiments.studies.running import (
    QUICK,
    SAMPLED_RATE,
    engine_counts,
    integration_floor,
    metric_array,
)
from pinilc.markdown import fmt, table
from pinilc.sim.scenario import COORDINATES, Scenario

TITLE = "Long-run learning: 50 iterations of eq. (7)"
DESCRIPTION = "50 iterations of eq. (7) per coordinate; theta_5 mechanism"
#: iterations whose time series the runs keep
KEEP = (1, 5, -1)


def _base(quick: bool) -> Scenario:
    base = Scenario.paper().replace(iterations=3 if quick else 50)
    return base.replace(**QUICK) if quick else base


def plan(quick: bool = False) -> dict[str, Scenario]:
    """Every coordinate with and without the disturbance, tanh, and a 10 kHz sampled law."""
    base = _base(quick)
    scen = {}
    for c in COORDINATES:
        for a in (1.0, 0.0):
            scen[f"{c} | d_m~U[-{a:g},{a:g}]" if a else f"{c} | no disturbance"] = base.replace(
                name=f"long-{c}-{a:g}", coordinate=c, disturbance_amplitude=a)
    scen["screw_angle | d_m~U[-1,1] | tanh eps=1e-3"] = base.replace(
        name="long-screw_angle-tanh", sign="tanh", sign_epsilon=1e-3)
    rate = SAMPLED_RATE
    scen[f"nut_position | d_m~U[-1,1] | {rate / 1000:g} kHz sampled"] = base.replace(
        name="long-nut_position-sampled", coordinate="nut_position", control_rate=rate,
        dt=min(base.dt, 1.0 / rate))
    return scen


def _joint_verdicts(e: np.ndarray, floor: np.ndarray) -> list[str]:
    last, first10 = e[-1], e[min(9, len(e) - 1)]
    out = []
    for j in range(3):
        if last[j] <= 1.5 * floor[j]:
            out.append("floor")
        elif last[j] < 0.5 * first10[j]:
            out.append("falls")
        elif last[j] > 2.0 * first10[j]:
            out.append("grows")
        else:
            out.append("stalls")
    return out


def measure(runs: dict, quick: bool = False) -> dict:
    """Per run the errors, theta and sliding, the per-joint verdicts, the floor and the
    mechanism's numbers and verdicts."""
    base = _base(quick)
    floor = integration_floor(base)
    table_ = {}
    for label, s in runs.items():
        e = metric_array(s)
        th = s.get("theta")
        n = len(e)
        dth = np.asarray(th["dtheta5_mean"]) if th else np.full(n, np.nan)
        table_[label] = {"status": s["status"], "message": s["message"],
                         "max_abs_e": e.tolist(), "max_abs_edot": s["metrics"]["max_abs_edot"],
                         "theta_abs_max": th["abs_max"] if th else None,
                         "theta5_mean": th["theta5_mean"] if th else None,
                         "dtheta5_mean": dth.tolist(),
                         "sliding_fraction": np.asarray(s["sliding"]).tolist(),
                         "verdict": _joint_verdicts(e, floor), "wall_time": s["wall_time"]}
    key = next(k for k in runs if k.startswith("screw_angle | d_m"))
    theta5 = [np.asarray(t["theta_abs_max"])[:, 4] for t in table_.values() if t["theta_abs_max"]]
    return {"runs": table_, "floor": floor.tolist(), "quick": quick,
            "setting": {"iterations": base.iterations, "dt": base.dt, "rate": SAMPLED_RATE},
            "engines": engine_counts(runs),
            "mechanism": _mechanism(runs),
            # eq. (7) lets theta_5 only grow: checked on every run's max_t theta_5
            "theta5_nondecreasing": bool(all(np.all(np.diff(t5) >= 0) for t5 in theta5)),
            "theta_t": {"run": key, "trials": {
                it: {"t": d["t"], "theta": d["theta"]}
                for it, d in runs[key]["trials"].items() if d["theta"] is not None}}}


def _mechanism(runs: dict) -> dict:
    """The numbers and verdicts of the mechanism section."""
    key = next(k for k in runs if k.startswith("screw_angle | d_m") and "tanh" not in k)
    s = runs[key]
    th = s["theta"]
    n = len(th["abs_max"])
    dth = np.asarray(th["dtheta5_mean"])
    th5 = np.asarray(th["abs_max"])[:, 4]
    small = dth < 1e-3 * np.maximum(th5, 1e-300)
    stop = next((i + 1 for i in range(1, n) if np.all(small[i:])), None)
    out = {"run": key, "iterations": n, "theta5_first": float(th5[0]),
           "theta5_last": float(th5[-1]), "theta5_grows": bool(th5[-1] > th5[0]),
           "dtheta5_second": float(dth[1] if n > 1 else dth[0]), "dtheta5_last": float(dth[-1]),
           "stop": stop, "sliding_last": np.asarray(s["sliding"])[-1].tolist()}
    tanh = next((k for k in runs if "tanh" in k), None)
    if tanh is not None and runs[tanh].get("theta"):
        t5 = runs[tanh]["theta"]
        d5 = np.asarray(t5["dtheta5_mean"])
        m5 = np.asarray(t5["abs_max"])[:, 4]
        tail = d5[-min(10, len(d5)):]
        sl = np.asarray(runs[tanh]["sliding"])[-1]
        out["tanh"] = {"run": tanh, "iterations": len(m5), "theta5_last": float(m5[-1]),
                       "tail_iterations": len(tail), "mean_increment_tail": float(tail.mean()),
                       "drifting": bool(np.all(tail > 0)), "sliding_last": sl.tolist(),
                       "never_slides": bool(np.all(sl == 0))}
    smp = next((k for k in runs if "sampled" in k), None)
    if smp is not None and runs[smp].get("theta"):
        s = runs[smp]
        th = np.asarray(s["theta"]["abs_max"])
        e = metric_array(s)
        best = int(np.argmin(e[:, 1])) + 1
        out["sampled"] = {"run": smp, "status": s["status"], "message": s["message"],
                          "iterations": len(th), "theta5_first": float(th[0, 4]),
                          "theta5_last": float(th[-1, 4]), "theta1_first": float(th[0, 0]),
                          "theta1_last": float(th[-1, 0]),
                          "theta5_grows": bool(th[-1, 4] > th[0, 4]),
                          "best_iteration_e2": best, "best_e2": float(e[best - 1, 1]),
                          "last_e2": float(e[-1, 1])}
    return out


def render(tables: dict) -> tuple[list[str], list]:
    """The report lines and ``[(name, figure, caption)]``, from :func:`measure`'s tables."""
    st, runs, floor = tables["setting"], tables["runs"], tables["floor"]
    n_it, rate = st["iterations"], st["rate"]
    setting = (
        f"Setting: the paper's experiment (eq. (7), Kp = Kd = 10, Gamma = 15 I5, 4 s trials, "
        f"dt = {st['dt']:g} s, implicit scheme, exact sgn unless noted) run for {n_it} "
        "iterations in each joint-1 coordinate, with the paper's disturbance "
        "(d_m ~ U[-1, 1] drawn per iteration, seed 0) and without it. Two more runs: the "
        "boundary layer tanh(e'/1e-3) in place of sgn(e'), and a sampled-data (digital) "
        f"controller at {rate / 1000:g} kHz with zero-order hold in `nut_position` (the law "
        "evaluated from the measured e' at each sample; `screw_angle` cannot run sampled at "
        "this rate, see the study `actuator`).")
    L = opening(setting, tables["engines"])
    rows = []
    for label, t in runs.items():
        e = np.asarray(t["max_abs_e"], dtype=float)
        n = len(e)
        th5 = (np.asarray(t["theta_abs_max"])[:, 4] if t["theta_abs_max"]
               else np.full(n, np.nan))
        slide = np.asarray(t["sliding_fraction"])
        rows.append([label, status_text(t), n] + [fmt(x) for x in e[0]]
                    + [fmt(x) for x in e[-1]]
                    + [", ".join(t["verdict"]), fmt(th5[-1]), fmt(t["dtheta5_mean"][-1]),
                       "—" if "sampled" in label else "/".join(f"{x:.2f}" for x in slide[-1])])
    L += ["### Errors over the iterations", ""]
    L.append(table(["run", "status", "iterations", "max|e1| it 1", "max|e2| it 1",
                    "max|e3| it 1", "max|e1| last", "max|e2| last", "max|e3| last",
                    "verdict j1, j2, j3", "max theta_5 last", "mean d theta_5 last",
                    "sliding fraction last (j1/j2/j3)"], rows))
    L.append("")
    L.append("Verdict rule, per joint: **floor** if the last max|e_j| is within 1.5x the "
             "integration floor dt/2 max_t|q'_jd(t) - q'_jd(0)| (= "
             + ", ".join(fmt(x) for x in floor) + " for joints 1-3 with joint 1 in the "
             "coordinate's unit) — the error the semi-implicit Euler position update leaves even "
             "when the velocity tracks exactly; otherwise **falls** if it is below half its "
             "value at iteration 10, **grows** if above twice it, else **stalls**. The sliding "
             "fraction is the share of stored samples at which the implicit step ended exactly "
             "on e'_j = 0 (the sliding mode of sgn(e')).")
    L.append("")
    pick = pick_iterations(n_it)
    for label in [k for k in runs if k.startswith("screw_angle")]:
        t = runs[label]
        e = t["max_abs_e"]
        rows = []
        for i in pick:
            if i > len(e):
                continue
            r = [i] + [fmt(x) for x in e[i - 1]]
            if t["theta_abs_max"]:
                r += [fmt(t["theta_abs_max"][i - 1][4]), fmt(t["theta5_mean"][i - 1]),
                      fmt(t["dtheta5_mean"][i - 1])]
            rows.append(r)
        L += [f"`{label}`:", ""]
        L.append(table(["iteration", "max|e1| [rad]", "max|e2| [rad]", "max|e3| [rad]",
                        "max_t theta_5", "mean_t theta_5", "mean_t (theta_5,i - theta_5,i-1)"],
                       rows))
        L.append("")
    L += render_mechanism(tables["mechanism"], tables["quick"])
    return L, _figures(tables)


def render_mechanism(m: dict, quick: bool) -> list[str]:
    """The mechanism section; each measured claim follows its verdict in ``m``."""
    L = ["### Mechanism", ""]
    L.append(
        "Under eq. (7) theta_5 is updated by gamma_5 sgn(e')^T e' = gamma_5 |e'|_1 >= 0 at every "
        "t of every trial, so it can only grow, and it stops growing only at the instants where "
        "e' = 0 on every joint. The implicit (Acary-Brogliato) step can land exactly there: "
        "where theta_5(t) exceeds the torque the rest of the law leaves uncovered at t (mostly "
        "the inertia term M q''_d, which psi does not contain, plus the disturbance), the step "
        "ends on the sliding set e'_j = 0 and that t stops contributing. The psi part of theta "
        "(theta_1..3) learns a time function, not constants: it absorbs what it can of "
        "M q''_d along the trajectory (its psi entries vanish with sin q3 and with the "
        "velocities, where only theta_5 can act).")
    L.append("")
    n, stop = m["iterations"], m["stop"]
    L.append(f"Measured in `{m['run']}`: max_t theta_5 "
             + ("grows from" if m["theta5_grows"] else "does not grow: it goes from")
             + f" {fmt(m['theta5_first'])} (iteration 1) to "
             f"{fmt(m['theta5_last'])} (iteration {n}); the mean increment falls from "
             f"{fmt(m['dtheta5_second'])} (iteration 2) to {fmt(m['dtheta5_last'])} "
             f"(iteration {n})"
             + (f" and is below 0.1 % of max theta_5 from iteration {stop} on" if stop else "")
             + "; the sliding fraction of the last iteration is "
             + "/".join(f"{x:.2f}" for x in m["sliding_last"]) + " (joints 1/2/3).")
    L.append("")
    tn = m.get("tanh")
    if tn is not None:
        sl = "/".join(f"{x:.2f}" for x in tn["sliding_last"])
        L.append(
            f"With the boundary layer (`{tn['run']}`) the step "
            + (f"never ends exactly on e' = 0 (sliding fraction {sl})" if tn["never_slides"]
               else f"still ends exactly on e' = 0 at some samples (sliding fraction {sl})")
            + (", so theta_5 never freezes: " if tn["drifting"] else ": ")
            + f"max_t theta_5 = {fmt(tn['theta5_last'])} after {tn['iterations']} iterations; "
            f"its mean increment over the last {tn['tail_iterations']} iterations is "
            f"{fmt(tn['mean_increment_tail'])} per iteration"
            + (" and positive in every one of them — a drift in the iteration domain, slow "
               "(the increments are gamma_5 |e'|_1 of an error already inside the boundary "
               "layer) but without any bound in eq. (7)." if tn["drifting"] else "."))
        L.append("")
        if tn["drifting"]:
            L.append("The same holds for every discretisation that does not resolve the sliding "
                     "mode exactly (explicit steps, a sampled controller, measurement noise): "
                     "eq. (7) has no bound on theta_5 there, which is what the robust variants "
                     "(study `robust`) add.")
            L.append("")
    sm = m.get("sampled")
    if sm is not None:
        best = sm["best_iteration_e2"]
        L.append(
            f"With the sampled controller (`{sm['run']}`) e' is measured, not solved for, so it "
            + ("is never exactly 0 and every sample adds gamma_5 |e'|_1 > 0: "
               if sm["theta5_grows"] else "need not be 0; ")
            + f"max_t theta_5 goes {fmt(sm['theta5_first'])} -> {fmt(sm['theta5_last'])} over "
            f"{sm['iterations']} iterations and max_t |theta_1| {fmt(sm['theta1_first'])} -> "
            f"{fmt(sm['theta1_last'])}. The joint-2 error is smallest at iteration {best} "
            f"({fmt(sm['best_e2'])} rad) and then "
            + (f"grows until the run diverges: {sm['message']}." if sm["status"] != "ok" else
               f"ends at {fmt(sm['last_e2'])} rad."))
        L.append("")
    if quick:
        L.append("(Quick mode: 3 short iterations; the mechanism statements above are about the "
                 "full run.)")
        L.append("")
    return L


def _style(label: str) -> str:
    return ("--" if "no disturbance" in label else "-." if "tanh" in label
            else ":" if "sampled" in label else "-")


def _figures(tables: dict) -> list:
    runs, n_it = tables["runs"], tables["setting"]["iterations"]
    figs = []
    fig, axes = figure(1, 3, figsize=(13.0, 4.2))
    for label, t in runs.items():
        e = np.asarray(t["max_abs_e"], dtype=float)
        it = np.arange(1, len(e) + 1)
        for j in range(3):
            semilog(axes[0, j], it, e[:, j], ls=_style(label), label=label)
    for j in range(3):
        axes[0, j].set_title(f"joint {j + 1}: max |e_{j + 1}| per iteration")
        iteration_axis(axes[0, j], n_it)
        axes[0, j].grid(True, which="both", alpha=0.3)
    axes[0, 0].set_ylabel("max |e| [rad or m (joint 1), rad]")
    axes[0, 2].legend(fontsize=7)
    figs.append(("long_run_errors", fig, "max |e_j| per iteration over the long run (log "
                 "scale); solid: paper's disturbance, dashed: none, dash-dot: tanh boundary "
                 "layer, dotted: sampled-data controller"))
    fig, axes = figure(1, 2, figsize=(12.0, 4.2))
    for label, t in runs.items():
        if not t["theta_abs_max"]:
            continue
        it = np.arange(1, len(t["theta_abs_max"]) + 1)
        axes[0, 0].plot(it, np.asarray(t["theta_abs_max"])[:, 4], ls=_style(label), label=label)
        semilog(axes[0, 1], it, np.abs(t["dtheta5_mean"]), ls=_style(label), label=label)
    axes[0, 0].set_title("max_t theta_5 (the gain of sgn(e'))")
    axes[0, 1].set_title("mean_t increment of theta_5 over the previous trial")
    for ax in axes[0]:
        iteration_axis(ax, n_it)
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    figs.append(("long_run_theta5", fig,
                 "theta_5 never decreases under eq. (7): its growth per iteration is "
                 "gamma_5 |e'|_1 and stops where the implicit step slides (e' = 0)"
                 if tables["theta5_nondecreasing"] else
                 "max_t theta_5 and its mean increment per iteration (max_t theta_5 decreased "
                 "in at least one run)"))
    key, tr = tables["theta_t"]["run"], tables["theta_t"]["trials"]
    fig, axes = figure(5, 1, figsize=(8.0, 9.0))
    for it_label, d in tr.items():
        th = np.asarray(d["theta"])
        for j in range(5):
            axes[j, 0].plot(d["t"], th[:, j], label=f"iteration {it_label}")
    for j in range(5):
        axes[j, 0].set_ylabel(f"theta_{j + 1}")
        axes[j, 0].grid(True, alpha=0.3)
    axes[4, 0].set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7)
    figs.append(("long_run_theta_t", fig, f"theta(t) of `{key}` at iterations "
                 + ", ".join(tr.keys())))
    return figs


__all__ = ["DESCRIPTION", "KEEP", "TITLE", "measure", "plan", "render"]
