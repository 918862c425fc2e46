"""Study ``servo_rate``: eq. (7) on a real servo, sampled at 1-10 kHz with a zero-order
hold against the implicit discrete-time law of :mod:`pinilc.sim.kernel.servo`, in every joint-1
coordinate, with and without a one-sample computation delay, over 100 iterations with the
paper's disturbance."""

from __future__ import annotations

import numpy as np

from pinilc.experiments.studies.drawing import engines_line, figure, iteration_axis, semilog
from pinilc.experiments.studies.running import J1_UNIT, engine_counts, metric_array
from pinilc.markdown import fmt, table
from pinilc.sim.scenario import COORDINATES, Scenario

TITLE = "Servo-rate control: the adaptive ILC sampled at 1-10 kHz"
DESCRIPTION = "eq. (7) at 1-10 kHz: zero-order hold against the implicit law, delay 0 and 1"
KEEP = (-1,)

#: control rates [Hz]
RATES = (1000.0, 2000.0, 4000.0, 10000.0)
#: computation delays [samples]
DELAYS = (0, 1)
#: the Q-filter's cutoff [Hz] of the last law (50 Hz measured: joint 2 4.5x worse at 1 kHz;
#: 200 Hz: 0.8x, in `nut_position` with the observer and a one-sample delay)
Q_CUTOFF = 200.0
#: the sampled laws: label -> scenario changes
LAWS = {
    "zoh eq. (7)": dict(servo_law="zoh"),
    "implicit": dict(servo_law="implicit"),
    "implicit + observer": dict(servo_law="implicit", disturbance_observer=1.0,
                                observer_order=1),
    "implicit + observer + Q": dict(servo_law="implicit", disturbance_observer=1.0,
                                    observer_order=1, q_filter_cutoff=Q_CUTOFF),
}
#: the servo-rate goal: at 1 kHz with a one-sample delay, max|e| within these factors of the
#: continuous-time law's (joint 1, joints 2-3) at the compared iterations
GOAL_RATE = 1000.0
GOAL_DELAY = 1
GOAL_FACTORS = (5.0, 2.0, 2.0)
#: boundedness: every iteration done, and max_t |theta| of the second half of the iterations
#: at most this factor times the first half's (per component)
THETA_GROWTH = 2.0


def _setting(quick: bool):
    """(base scenario, rates, compared iterations)."""
    base = Scenario.paper().replace(iterations=100, output_rate=1000.0)
    if quick:
        return (base.replace(iterations=3, duration=0.5, dt=2.5e-4, output_rate=200.0),
                (1000.0, 4000.0), (2, 3))
    return base, RATES, (20, 100)


def label_of(coordinate: str, rate: float | None, law: str = "", delay: int = 0) -> str:
    if rate is None:
        return f"{coordinate} | continuous"
    return f"{coordinate} | {rate / 1000:g} kHz | {law} | d={delay}"


def plan(quick: bool = False) -> dict[str, Scenario]:
    """Every coordinate x rate x law x delay, and the continuous-time law per coordinate."""
    base, rates, _ = _setting(quick)
    scen = {}
    for c in COORDINATES:
        scen[label_of(c, None)] = base.replace(name=f"servo-{c}-continuous", coordinate=c)
        for r in rates:
            for law, ch in LAWS.items():
                for d in DELAYS:
                    tag = law.replace(" + ", "-").replace(" ", "").replace(".", "")
                    scen[label_of(c, r, law, d)] = base.replace(
                        name=f"servo-{c}-{r:g}-{tag}-d{d}", coordinate=c, control_rate=r,
                        control_delay=d, **ch)
    return scen


def bounded(status: str, iterations: int, n_it: int, theta_max: np.ndarray | None) -> bool:
    """The study's boundedness rule (stated in the report)."""
    if status != "ok" or iterations != n_it:
        return False
    if theta_max is None or len(theta_max) < 2:
        return True
    th = np.asarray(theta_max, dtype=float)
    if not np.all(np.isfinite(th)):
        return False
    half = len(th) // 2
    return bool(np.all(th[half:].max(axis=0) <= THETA_GROWTH * th[:half].max(axis=0) + 1e-9))


def measure(runs: dict, quick: bool = False) -> dict:
    """Per run: status, iterations done, max|e_j| per iteration, max_t|theta| per iteration,
    the boundedness verdict, max|e| and its ratio to the continuous-time law at the compared
    iterations; the goal's verdicts at 1 kHz with a one-sample delay."""
    base, rates, compare = _setting(quick)
    n_it = base.iterations
    cont = {c: metric_array(runs[label_of(c, None)]) for c in COORDINATES}
    out: dict = {}
    for label, s in runs.items():
        e = metric_array(s)
        th = (np.asarray(s["theta"]["abs_max"], dtype=float) if s.get("theta") else None)
        c = label.split(" | ")[0]
        t = {"status": s["status"], "message": s["message"], "iterations_done": len(e),
             "max_abs_e": e.tolist(),
             "theta_max": None if th is None else th.max(axis=1).tolist(),
             "bounded": bounded(s["status"], len(e), n_it, th)}
        at, ratio = {}, {}
        for it in compare:
            if len(e) >= it:
                at[str(it)] = e[it - 1].tolist()
                ratio[str(it)] = (e[it - 1] / cont[c][it - 1]).tolist()
        t["max_abs_e_at"], t["ratio_at"] = at, ratio
        half = len(e) // 2
        t["e_growth"] = (float(np.max(e[half:].max(axis=0) / e[:half].max(axis=0)))
                         if half >= 1 else None)
        out[label] = t
    goal_rate = GOAL_RATE if GOAL_RATE in rates else rates[0]
    goals = {}
    for c in COORDINATES:
        for law in LAWS:
            t = out[label_of(c, goal_rate, law, GOAL_DELAY)]
            met = {it: (t["bounded"] and it in t["ratio_at"]
                        and all(r <= f for r, f in zip(t["ratio_at"][it], GOAL_FACTORS)))
                   for it in map(str, compare)}
            goals[f"{c} | {law}"] = {"bounded": t["bounded"], "met": met,
                                     "reached": bool(all(met.values()))}
    survivors = {f"{c} | {law} | d={d}": [r for r in rates
                                           if out[label_of(c, r, law, d)]["bounded"]]
                 for c in COORDINATES for law in LAWS for d in DELAYS}
    return {"runs": out, "goals": goals, "survivors": survivors,
            "engines": engine_counts(runs),
            "setting": {"rates": list(rates), "compare": list(compare), "iterations": n_it,
                        "dt": base.dt, "goal_rate": goal_rate, "goal_delay": GOAL_DELAY,
                        "goal_factors": list(GOAL_FACTORS), "q_cutoff": Q_CUTOFF,
                        "theta_growth": THETA_GROWTH, "laws": list(LAWS)}}


def _yes(x: bool) -> str:
    return "yes" if x else "**no**"


def render(tables: dict) -> tuple[list[str], list]:
    """The report lines and ``[(name, figure, caption)]``, from :func:`measure`'s tables."""
    runs, st, goals = tables["runs"], tables["setting"], tables["goals"]
    rates, compare, n_it = st["rates"], st["compare"], st["iterations"]
    L = [engines_line(tables["engines"]), ""]
    L.append(f"Plant step dt = {st['dt']:g} s, {n_it} iterations with the paper's disturbance "
             "(d_m uniform in [-1, 1] per iteration, seed 0) and gains (Kp = Kd = 10, Gamma = "
             "15 I5). The laws (pinilc.sim.kernel.servo): `zoh eq. (7)` evaluates eq. (7) at the "
             "measured e, e' and holds it; `implicit` predicts the next-sample velocity error "
             "with the nominal model and solves the sign inclusion exactly (implicit "
             "discrete-time sliding mode); `+ observer` adds the last sample's prediction error "
             "as a disturbance estimate, extrapolated linearly (disturbance_observer = 1, "
             f"observer_order = 1); `+ Q` low-pass filters theta between iterations (zero phase, "
             f"{st['q_cutoff']:g} Hz). A delay d = 1 applies each command one sample late; the "
             "implicit law predicts over it with its model and looks ahead one sample in the "
             "previous trial's memory.")
    L.append("")
    L.append(f"Rule: **bounded** if all {n_it} iterations ran and max_t |theta_j| over the "
             f"second half of the iterations is at most {st['theta_growth']:g}x the first "
             "half's, for every component.")
    L.append("")
    L += [f"### The goal: {st['goal_rate'] / 1000:g} kHz, delay {st['goal_delay']}", ""]
    f1, f2, _ = st["goal_factors"]
    L.append(f"Goal: bounded, and max|e| within {f1:g}x of the continuous-time "
             f"law's on joint 1 and {f2:g}x on joints 2-3, at iterations "
             + " and ".join(str(i) for i in compare) + ".")
    L.append("")
    rows = []
    for c in COORDINATES:
        for law in st["laws"]:
            t = runs[label_of(c, st["goal_rate"], law, st["goal_delay"])]
            row = [f"`{c}`", law, _yes(t["bounded"])]
            for it in map(str, compare):
                e = t["max_abs_e_at"].get(it)
                r = t["ratio_at"].get(it)
                row.append(", ".join(fmt(x) for x in e) if e else "-")
                row.append(", ".join(f"{x:.3g}" for x in r) if r else "-")
            row.append(f"{t['e_growth']:.3g}" if t.get("e_growth") is not None else "-")
            g = goals[f"{c} | {law}"]
            row.append("**reached**" if g["reached"] else "not reached")
            rows.append(row)
    head = ["coordinate", "law", "bounded"]
    for it in compare:
        head += [f"max|e| it. {it} (j1, j2, j3)", f"ratio to continuous it. {it}"]
    L.append(table(head + ["max|e| growth", "goal"], rows))
    L.append("")
    L.append("max|e| growth: the largest over the joints of max|e_j| over the second half of the "
             "iterations divided by the first half's (> 1: the error grows).")
    L.append("")
    L.append("Continuous-time law (implicit step at dt), max|e| at iterations "
             + " and ".join(str(i) for i in compare) + ": "
             + "; ".join(f"`{c}` " + " / ".join(
                 ", ".join(fmt(x) for x in runs[label_of(c, None)]["max_abs_e_at"][str(i)])
                 for i in compare if str(i) in runs[label_of(c, None)]["max_abs_e_at"])
                 for c in COORDINATES)
             + f" (joint 1 in {J1_UNIT['screw_angle']} of motor angle in `screw_angle`, m of "
             "nut travel otherwise; joints 2-3 in rad).")
    L.append("")
    L += ["### Every rate", ""]
    rows = []
    for c in COORDINATES:
        for law in st["laws"]:
            for d in (0, 1):
                cells = []
                for r in rates:
                    t = runs[label_of(c, r, law, d)]
                    last = str(compare[-1])
                    if not t["bounded"]:
                        cells.append(f"unbounded ({t['iterations_done']} it.)")
                    else:
                        cells.append("x" + ", ".join(f"{x:.3g}" for x in t["ratio_at"][last]))
                rows.append([f"`{c}`", law, d] + cells)
    L.append(f"Bounded?, and the ratio of max|e_j| to the continuous-time law's at iteration "
             f"{compare[-1]}:")
    L.append("")
    L.append(table(["coordinate", "law", "delay"] + [f"{r / 1000:g} kHz" for r in rates], rows))
    L.append("")
    figs = []
    fig, axes = figure(2, 3, figsize=(14.0, 7.0), sharex=True)
    for ci, c in enumerate(COORDINATES):
        cont = np.asarray(runs[label_of(c, None)]["max_abs_e"], dtype=float)
        for row, j in enumerate((0, 2)):
            ax = axes[row, ci]
            ax.semilogy(np.arange(1, len(cont) + 1), cont[:, j], "k:", lw=1.2,
                        label="continuous")
            for li, law in enumerate(st["laws"]):
                e = np.asarray(runs[label_of(c, st["goal_rate"], law, st["goal_delay"])]
                               ["max_abs_e"], dtype=float).reshape(-1, 3)
                if len(e):
                    semilog(ax, np.arange(1, len(e) + 1), e[:, j], color=f"C{li}", label=law,
                            marker="." if len(e) < 3 else None)
            ax.set_title(f"{c}: max|e_{j + 1}|, {st['goal_rate'] / 1000:g} kHz, "
                         f"d = {st['goal_delay']}", fontsize=9)
            ax.grid(True, which="both", alpha=0.3)
            iteration_axis(ax, n_it)
    axes[0, 0].legend(fontsize=7)
    figs.append(("servo_rate_iterations", fig, f"max |e_1| and max |e_3| per iteration at "
                 f"{st['goal_rate'] / 1000:g} kHz with a {st['goal_delay']}-sample delay "
                 "(dotted: the continuous-time law; a line that stops diverged)"))
    fig, axes = figure(1, 3, figsize=(14.0, 4.2), sharex=False)
    last = str(compare[-1])
    for ci, c in enumerate(COORDINATES):
        ax = axes[0, ci]
        for li, law in enumerate(st["laws"]):
            for d, ls in ((0, "-"), (1, "--")):
                vals = [(max(runs[label_of(c, r, law, d)]["ratio_at"][last])
                         if runs[label_of(c, r, law, d)]["bounded"] else np.nan) for r in rates]
                ax.plot([r / 1000 for r in rates], vals, color=f"C{li}", ls=ls, marker="o",
                        label=f"{law}, d={d}")
        ax.axhline(1.0, color="k", lw=0.8, ls=":")
        ax.set_yscale("log")
        ax.set_xlabel("control rate [kHz]")
        ax.set_title(f"{c}: max_j ratio to continuous, iteration {last}", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize=6)
    figs.append(("servo_rate_rates", fig, "the worst joint's max|e| over the continuous-time "
                 f"law's at iteration {last} against the rate (missing points: unbounded)"))
    return L, figs


__all__ = ["DELAYS", "DESCRIPTION", "GOAL_DELAY", "GOAL_FACTORS", "GOAL_RATE", "KEEP", "LAWS",
           "Q_CUTOFF", "RATES", "THETA_GROWTH", "TITLE", "bounded", "label_of", "measure", "plan",
           "render"]
