"""``pinilc reproduce``: every result of the paper's §III, with figures, tables and REPORT.md.

Studies (each a list of scenarios derived from ``Scenario.paper()``):

``main``
    The paper's experiment (adaptive ILC, 5 iterations of 4 s, d_m ~ U[-1, 1]) in each joint-1
    coordinate -> Figs. 3, 4, 5.
``lambda``
    §III.C: the screw's Lambda pairs quoted by the paper (0.2064/0.1046 and 0.3064/0.1428)
    and the pairs eq. (4) gives for f = 0.15 and f = 0.19, in the coordinates that have a
    screw (``screw_angle``, ``nut_position``) -> Figs. 6, 7.
``baselines``
    PD, PD+, computed torque, Arimoto ILC and the adaptive ILC on the same experiment.
``steps``
    Step convergence: max |e| per iteration at dt, dt/2, dt/4 in each coordinate (implicit
    scheme) and the explicit scheme at the same steps in ``screw_angle``.
``screw``
    The conclusion's claim: friction and thread angle against the final error (eq. (4) Lambda).

Everything is computed here; :mod:`pinilc.output.report` only renders what this module measured.
"""

from __future__ import annotations

import json
import shutil
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from pinilc.errors import InvalidParameterError, OutputError
from pinilc.files import is_temp_name, remove_stale, replace_dir, temp_dir_beside
from pinilc.sim.engines import ENGINES
from pinilc.sim.scenario import Scenario
from pinilc.validation import check_choice

COORDINATES = ("screw_angle", "nut_position", "direct")
QUOTED = {"quoted f=0.15 (0.2064/0.1046)": (0.2064, 0.1046),
          "quoted f=0.19 (0.3064/0.1428)": (0.3064, 0.1428)}
FRICTIONS = (0.05, 0.10, 0.15, 0.19, 0.25)
THREAD_ANGLES = (5.0, 10.0, 15.0, 20.0, 30.0)
BASELINES = ("pd", "pd_plus", "computed_torque", "arimoto_ilc", "adaptive_ilc")


#: the gallery's figures, which the README and docs/guide.md show (copied by ``pinilc reproduce
#: --gallery DIR``)
GALLERY = ("fig3_position_errors_screw_angle", "fig4_velocity_errors_screw_angle",
           "fig5_max_errors_screw_angle", "fig5_max_errors_direct",
           "fig6_screw_velocity_error_screw_angle", "fig7_screw_angle_error_screw_angle",
           "step_convergence", "baselines_direct")


def copy_gallery(figures: dict, directory) -> list[Path]:
    """Copy the PNGs of :data:`GALLERY` into ``directory`` (atomically, one by one)."""
    from pinilc.files import atomic_write as _atomic_write

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    out = []
    for name in GALLERY:
        for p in figures.get(name, []):
            if p.endswith(".png"):
                dest = d / f"{name}.png"
                _atomic_write(dest, Path(p).read_bytes())
                out.append(dest)
    return out


#: steps of the fine step study (explicit vs implicit near the explicit stability limit);
#: run only with the compiled engine (8e6 steps per trial at 5e-7 s)
FINE_STEPS = (2e-6, 1e-6, 5e-7)


def plan(base: Scenario | None = None, quick: bool = False,
         engine: str = "pinocchio") -> dict[str, dict[str, Scenario]]:
    """All scenarios of the reproduction, by study and label."""
    base = Scenario.paper() if base is None else base
    if quick:
        base = base.replace(iterations=2, duration=0.5, dt=1e-3, output_rate=200.0)
    studies: dict[str, dict[str, Scenario]] = {}
    studies["main"] = {c: base.replace(name=f"paper-{c}", coordinate=c) for c in COORDINATES}
    lam = {}
    for c in ("screw_angle", "nut_position"):
        for label, (lu, ld) in QUOTED.items():
            lam[f"{c} | {label}"] = base.replace(name=f"lambda-{c}-{label.split()[1]}-quoted",
                                                 coordinate=c, lambda_up=lu, lambda_down=ld)
        for f in (0.15, 0.19):
            lam[f"{c} | eq. (4) f={f}"] = base.replace(name=f"lambda-{c}-f={f}-eq4",
                                                      coordinate=c, friction=f)
    studies["lambda"] = lam
    studies["baselines"] = {
        f"{c} | {ctrl}": base.replace(name=f"baseline-{c}-{ctrl}", coordinate=c, controller=ctrl)
        for c in ("screw_angle", "direct") for ctrl in BASELINES}
    steps = {}
    dts = (base.dt, base.dt / 2, base.dt / 4)
    for c in COORDINATES:
        for dt in dts:
            steps[f"{c} | implicit | dt={dt:g}"] = base.replace(name=f"steps-{c}-implicit-{dt:g}",
                                                               coordinate=c, dt=dt)
    for dt in dts:
        steps[f"screw_angle | explicit | dt={dt:g}"] = base.replace(
            name=f"steps-screw_angle-explicit-{dt:g}", coordinate="screw_angle", dt=dt,
            scheme="explicit")
    studies["steps"] = steps
    if engine in ("auto", "compiled") and not quick:
        studies["steps_fine"] = {
            f"screw_angle | {scheme} | dt={dt:g}": base.replace(
                name=f"steps-fine-{scheme}-{dt:g}", coordinate="screw_angle", dt=dt,
                scheme=scheme, iterations=1)
            for scheme in ("explicit", "implicit") for dt in FINE_STEPS}
    screw = {}
    for f in (FRICTIONS[:3] if quick else FRICTIONS):
        screw[f"friction={f:g}"] = base.replace(name=f"screw-friction-{f:g}", friction=f)
    for a in (THREAD_ANGLES[:3] if quick else THREAD_ANGLES):
        screw[f"thread_angle={a:g}"] = base.replace(name=f"screw-thread-{a:g}", thread_angle=a)
    studies["screw"] = screw
    return studies


def reproduce(out, *, quick: bool = False, engine: str | None = None, progress: bool = True,
              base: Scenario | None = None, studies: tuple[str, ...] | None = None,
              gallery=None, workers: int | None = None) -> dict:
    """Run the reproduction and write figures, tables and ``REPORT.md`` into ``out``.

    ``gallery``: a directory to copy the gallery's figures into (:data:`GALLERY`).
    ``workers``: processes for the experiments (default: the machine's cores, at most 4; 1 runs
    every experiment in this process). The measurements do not depend on it.
    Returns a summary dict (paths and the measured tables).
    """
    engine = "auto" if engine is None else engine
    check_choice("engine", engine, ENGINES, context="reproduce")
    final = Path(out)
    _check_reproduction_dir(final)
    all_plans = plan(base, quick, engine)
    if studies is not None:
        unknown = set(studies) - set(all_plans)
        if unknown:
            raise InvalidParameterError("studies", sorted(unknown), ", ".join(all_plans))
        all_plans = {k: v for k, v in all_plans.items() if k in studies}
    # everything is written into a sibling directory that replaces ``out`` whole at the end:
    # an interrupted run leaves the previous reproduction intact (never an old REPORT.md beside
    # new experiments), and remove_stale deletes what interrupted runs left
    remove_stale(final.parent, final.name)
    out = temp_dir_beside(final)
    try:
        result = _reproduce_into(out, final, all_plans, quick, engine, progress, gallery,
                                 workers)
    except BaseException:
        shutil.rmtree(out, ignore_errors=True)
        raise
    return result


#: what a reproduction directory holds (anything else in ``out`` is someone else's)
OWN_ENTRIES = frozenset(("REPORT.md", "figures", "tables", "experiments"))


def _check_reproduction_dir(final: Path) -> None:
    """Refuse an ``out`` that holds files a reproduction did not write (they would be lost when
    the new reproduction replaces the directory)."""
    if not final.is_dir():
        return
    foreign = sorted(p.name for p in final.iterdir()
                     if p.name not in OWN_ENTRIES and not is_temp_name(p.name))
    if foreign:
        raise OutputError(final, "holds files a reproduction did not write ("
                          + ", ".join(foreign[:5]) + ("" if len(foreign) <= 5 else ", ...")
                          + "); choose an empty or new directory, or a previous reproduction's")


def _run_job(scenario: dict):
    """One experiment in a pool worker (the scenario as its dict)."""
    from pinilc.sim.simulate import run_experiment

    return run_experiment(Scenario.from_dict(scenario))


def _cost(sc: Scenario) -> float:
    """Relative cost: the steps of the experiment (the longest start first on the pool)."""
    return sc.iterations * sc.duration / sc.dt


def _reproduce_into(out, final, all_plans, quick, engine, progress, gallery,
                    workers=None) -> dict:
    from pinilc.output import report as report_mod
    from pinilc.sim.simulate import run_experiment

    (out / "figures").mkdir(parents=True, exist_ok=True)
    (out / "tables").mkdir(parents=True, exist_ok=True)
    n_total = sum(len(v) for v in all_plans.values())
    bar = on_build = None
    if progress:  # the stage (study), experiments done of total, the time left
        from tqdm.auto import tqdm

        from pinilc.sim.engines.build import print_note as on_build

        bar = tqdm(total=n_total, desc="reproduce", unit="experiment")
    t0 = time.perf_counter()
    jobs = [(study, label, sc.replace(engine=engine))
            for study, scenarios in all_plans.items() for label, sc in scenarios.items()]
    done: dict[tuple[str, str], object] = {}

    def finished(study, label, exp):
        done[study, label] = exp
        if bar is not None:
            bar.set_description(f"reproduce: {study}")
            bar.set_postfix_str(label)
            bar.update(1)

    # the first in this process (an engine build announces itself there), the rest on a
    # process pool (the experiments are independent; each result is the same as run alone)
    if jobs:
        study, label, sc = jobs[0]
        finished(study, label, run_experiment(sc, on_build=on_build))
    if workers is None:
        from pinilc.experiments.studies.running import default_workers

        workers = min(default_workers(), len(jobs) - 1)
    workers = int(workers)
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(_run_job, sc.to_dict()): (study, label)
                       for study, label, sc in sorted(jobs[1:], key=lambda j: -_cost(j[2]))}
            for future in as_completed(futures):
                finished(*futures[future], future.result())
    else:
        for study, label, sc in jobs[1:]:
            finished(study, label, run_experiment(sc, on_build=on_build))
    if bar is not None:
        bar.close()
    results: dict[str, dict] = {}
    for study, label, sc in jobs:  # in the plan's order
        exp = done[study, label]
        results.setdefault(study, {})[label] = exp
        if study in ("main", "lambda", "baselines"):
            exp.save(out / "experiments" / sc.name)
    wall = time.perf_counter() - t0
    tables = measure(results)
    tables["wall_time"] = wall
    tables["engine"] = ", ".join(sorted({exp.engine for runs in results.values()
                                         for exp in runs.values()}))
    tables["quick"] = quick
    _write_tables(out / "tables", tables)
    figures = make_figures(results, out / "figures", workers)
    report_mod.write_report(out, tables, figures)
    replace_dir(out, final)
    figures = {name: [str(final / Path(p).relative_to(out)) for p in paths]
               for name, paths in figures.items()}
    if gallery is not None:
        copy_gallery(figures, gallery)
    return {"report": final / "REPORT.md", "tables": tables, "figures": figures,
            "results": results}


# ---------------------------------------------------------------------------- measurements
def _final(exp, name="max_abs_e"):
    return exp.metric_array(name)[-1].tolist()


def measure(results: dict) -> dict:
    """The numbers the report states, computed from the experiments."""
    t: dict = {}
    if "main" in results:
        main = {}
        for c, exp in results["main"].items():
            e = exp.metric_array("max_abs_e")
            ed = exp.metric_array("max_abs_edot")
            main[c] = {"status": exp.status, "message": exp.message,
                       "max_abs_e": e.tolist(), "max_abs_edot": ed.tolist(),
                       "rms_e": exp.metric_array("rms_e").tolist(),
                       "monotone_e": [bool(np.all(np.diff(e[:, j]) <= 0)) for j in range(3)],
                       "reduction_e": (e[-1] / np.maximum(e[0], 1e-300)).tolist(),
                       "theta5_final": (float(exp.trials[-1].theta[-1, 4])
                                        if exp.trials[-1].theta is not None else None),
                       "disturbance": [tr.disturbance_amplitude for tr in exp.trials],
                       "seed": exp.seed}
        t["main"] = main
    if "lambda" in results:
        lam = {}
        for label, exp in results["lambda"].items():
            sc = exp.scenario
            lu, ld = sc.lambdas()
            lam[label] = {"coordinate": sc.coordinate, "lambda_up": lu, "lambda_down": ld,
                          "status": exp.status,
                          "final_max_abs_e1": _final(exp)[0],
                          "final_max_abs_edot1": _final(exp, "max_abs_edot")[0],
                          "final_rms_e1": _final(exp, "rms_e")[0],
                          "max_abs_e1": exp.metric_array("max_abs_e")[:, 0].tolist()}
        t["lambda"] = lam
    if "baselines" in results:
        t["baselines"] = {label: {"status": exp.status, "message": exp.message,
                                  "max_abs_e": exp.metric_array("max_abs_e").tolist(),
                                  "final_max_abs_e": _final(exp)}
                          for label, exp in results["baselines"].items()}
    if "steps" in results:
        t["steps"] = _step_rows(results["steps"])
        t["steps_summary"] = _step_summary(results["steps"])
    if "steps_fine" in results:
        t["steps_fine"] = {label: {"scheme": exp.scenario.scheme, "dt": exp.scenario.dt,
                                   "status": exp.status, "message": exp.message,
                                   "max_abs_e": (exp.metric_array("max_abs_e")[0].tolist()
                                                 if exp.trials else None)}
                           for label, exp in results["steps_fine"].items()}
    if "screw" in results:
        t["screw"] = {label: {"friction": exp.scenario.friction,
                              "thread_angle": exp.scenario.thread_angle,
                              "lambda_up": exp.scenario.lambdas()[0],
                              "lambda_down": exp.scenario.lambdas()[1],
                              "status": exp.status,
                              "final_max_abs_e": _final(exp),
                              "final_max_abs_edot": _final(exp, "max_abs_edot")}
                      for label, exp in results["screw"].items()}
    t["claims"] = claims(t)
    return t


def _step_rows(step_results: dict) -> list[dict]:
    """The rows of the step study: max|e| per experiment, iteration and joint (a failed run
    adds a row of joint 0 with its message)."""
    rows = []
    for exp in step_results.values():
        sc = exp.scenario
        for i, row in enumerate(exp.metric_array("max_abs_e"), 1):
            for j in range(3):
                rows.append({"coordinate": sc.coordinate, "scheme": sc.scheme, "dt": sc.dt,
                             "iteration": i, "joint": j + 1, "max_abs_e": float(row[j]),
                             "status": exp.status})
        if exp.status != "ok":
            rows.append({"coordinate": sc.coordinate, "scheme": sc.scheme, "dt": sc.dt,
                         "iteration": len(exp.trials), "joint": 0, "max_abs_e": float("nan"),
                         "status": exp.status, "message": exp.message})
    return rows


def spearman(x, y) -> float:
    """Spearman's rank correlation (ties get their average rank), NaN if x or y is constant."""
    from scipy.stats import spearmanr

    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan")  # undefined; spearmanr would warn and return NaN too
    return float(spearmanr(x, y).statistic)


#: the quoted f = 0.19 pair and eq. (4)'s, whose joint-1 errors say which Lambda matters
_QUOTED_019, _EQ4_019 = "quoted f=0.19 (0.3064/0.1428)", "eq. (4) f=0.19"
#: Lambda pairs compared by the §III.C claim: (smaller run, larger run, source)
LAMBDA_PAIRS = (("quoted f=0.15 (0.2064/0.1046)", _QUOTED_019, "quoted"),
                ("eq. (4) f=0.15", _EQ4_019, "eq. (4)"))


def claims(t: dict) -> dict:
    """Every verdict REPORT.md states, from the measured tables ``t`` (and the model's
    constants the sentences quote); :mod:`pinilc.output.report` prints by these only."""
    from pinilc.model.transmission import quoted_vs_eq4
    from pinilc.sim.simulate import build_plant

    sc = Scenario.paper()
    c: dict = {"quoted_vs_eq4": [quoted_vs_eq4(f) for f in (0.15, 0.19)]}
    q15, q19 = c["quoted_vs_eq4"]
    # "to 0.2 %" in the report: both ratios of the f = 0.15 pair within 0.2 %
    c["eq4_matches_015"] = bool(max(abs(q15["rel_diff_up"]), abs(q15["rel_diff_down"])) < 0.002)
    c["eq4_misses_019_up"] = bool(abs(q19["rel_diff_up"]) > 0.05)
    pl = build_plant(sc)
    ps = build_plant(sc.replace(coordinate="screw_angle"))
    c["model"] = {"hold_torque": pl.joint1_gravity(pl.lambda_up),
                  "m11_screw_angle": ps.joint1_mass(ps.lambda_up), "weight": ps.total_mass * ps.g,
                  "kp1": sc.kp[0], "disturbance_amplitude": sc.disturbance_amplitude}
    c["step_rule"] = {"floor": STEP_FLOOR, "rel": STEP_RULE_REL, "abs": STEP_RULE_ABS}
    if "main" in t:
        main = {}
        for coord, m in t["main"].items():
            fin = m["max_abs_e"][-1]
            v = {"factor5": all(r <= 0.2 for r in m["reduction_e"]),
                 "monotone": all(m["monotone_e"]), "accuracy_1pct": max(fin) < 0.01}
            e1, dm = np.array(m["max_abs_e"])[:, 0], np.array(m["disturbance"])
            neg, pos = e1[dm < 0], e1[dm >= 0]
            if coord != "direct" and len(neg) and len(pos):
                # joint 1 follows the draw: larger with d_m < 0, and not a steady decrease
                v["e1_mean_dm_negative"] = float(np.mean(neg))
                v["e1_mean_dm_nonnegative"] = float(np.mean(pos))
                v["e1_follows_disturbance"] = bool(np.mean(neg) > np.mean(pos)
                                                   and not m["monotone_e"][0])
            main[coord] = v
        c["main"] = main
    if "lambda" in t:
        lam, rows = t["lambda"], []
        for coord in ("screw_angle", "nut_position"):
            for small, large, what in LAMBDA_PAIRS:
                a, b = lam.get(f"{coord} | {small}"), lam.get(f"{coord} | {large}")
                if a is None or b is None:
                    continue
                rows.append({"coordinate": coord, "source": what, "small": f"{coord} | {small}",
                             "large": f"{coord} | {large}",
                             "holds": bool(b["final_max_abs_e1"] > a["final_max_abs_e1"]
                                           and b["final_max_abs_edot1"]
                                           > a["final_max_abs_edot1"])})
        c["lambda"] = rows
    if "screw" in t:
        screw = {}
        for key in ("friction", "thread_angle"):
            sel = sorted((m[key], m["final_max_abs_e"][0]) for label, m in t["screw"].items()
                         if label.startswith(key + "="))
            if len(sel) >= 2:
                vals = [s[1] for s in sel]
                screw[key] = {"values": [s[0] for s in sel], "final_max_abs_e1": vals,
                              "monotone": bool(np.all(np.diff(vals) >= 0))}
        c["screw"] = screw
        c["which_lambda"] = _which_lambda(t)
    if "baselines" in t:
        c["baselines"] = _baseline_claims(t["baselines"], c["model"])
    if "steps_summary" in t:
        implicit = [m for k, m in t["steps_summary"].items() if k.endswith("implicit")]
        if implicit:
            c["default_dt_rule_met"] = all(m["rule_met"] and m["rule_met"][0] for m in implicit)
    fine = t.get("steps_fine")
    if fine:
        ex = [m for m in fine.values() if m["scheme"] == "explicit" and m["max_abs_e"]]
        im = [m for m in fine.values() if m["scheme"] == "implicit" and m["max_abs_e"]]
        if len(ex) >= 2 and im:
            e1 = [m["max_abs_e"][0] for m in ex]
            ratio = min(e1) / im[-1]["max_abs_e"][0]
            c["fine"] = {"explicit_change": max(e1) / min(e1), "explicit_over_implicit": ratio,
                         "implicit_e1": im[-1]["max_abs_e"][0], "dt_first": ex[0]["dt"],
                         "dt_last": ex[-1]["dt"], "implicit_settles": bool(ratio > 2.0)}
    return c


def _which_lambda(t: dict) -> dict | None:
    """Rank correlations of the final joint-1 error with Lambda_u and Lambda_d (screw_angle)."""
    runs = list(t.get("screw", {}).values())
    runs += [{"lambda_up": m["lambda_up"], "lambda_down": m["lambda_down"],
              "final_max_abs_e": [m["final_max_abs_e1"]]}
             for m in t.get("lambda", {}).values() if m["coordinate"] == "screw_angle"]
    if len(runs) < 4:
        return None
    e1 = [m["final_max_abs_e"][0] for m in runs]
    out = {"runs": len(runs), "rho_up": spearman([m["lambda_up"] for m in runs], e1),
           "rho_down": spearman([m["lambda_down"] for m in runs], e1)}
    q = t.get("lambda", {}).get(f"screw_angle | {_QUOTED_019}")
    e = t.get("lambda", {}).get(f"screw_angle | {_EQ4_019}")
    if q is not None and e is not None:
        smaller = q["final_max_abs_e1"] < e["final_max_abs_e1"]
        pick = ("lambda_up", "lambda_down", "final_max_abs_e1")
        out["quoted"], out["eq4"] = ({k: m[k] for k in pick} for m in (q, e))
        out["quoted_smaller"] = bool(smaller)
        # larger Lambda_u but smaller Lambda_d and smaller error: the error follows Lambda_d
        out["follows_lambda_down"] = bool(smaller and q["lambda_up"] > e["lambda_up"]
                                          and q["lambda_down"] < e["lambda_down"])
    return out


def _baseline_claims(base: dict, model: dict) -> dict:
    """Verdicts of the baseline reading: computed torque loses the screw, PD lets the direct
    load sag by about M g / Kp, Arimoto learns on joints 2-3 only (screw_angle)."""
    out = {}
    ct, ref = base.get("screw_angle | computed_torque"), base.get("screw_angle | adaptive_ilc")
    if ct is not None and ref is not None:
        out["ct_loses_screw"] = bool(ct["status"] != "ok" or ct["final_max_abs_e"][0]
                                     > 10.0 * ref["final_max_abs_e"][0])
    pd = base.get("direct | pd")
    if pd is not None:
        out["pd_sags"] = bool(pd["final_max_abs_e"][0] > 0.5 * model["weight"] / model["kp1"])
    ar = base.get("screw_angle | arimoto_ilc")
    if ar is not None and ar["max_abs_e"]:
        first, last = ar["max_abs_e"][0], ar["final_max_abs_e"]
        out["arimoto_learns_23_not_1"] = bool(last[1] < first[1] and last[2] < first[2]
                                              and last[0] >= 0.5 * first[0])
    return out


#: The rule that decides the default dt: halving dt changes every per-iteration max|e| above
#: STEP_FLOOR (coordinate units, 0.1 % of the desired amplitude) by less than STEP_RULE_REL,
#: and every smaller one by less than STEP_RULE_ABS.
STEP_FLOOR = 1e-3
STEP_RULE_REL = 0.05
STEP_RULE_ABS = 5e-5


def _step_summary(step_results: dict) -> dict:
    """Per coordinate and scheme: between successive halvings of dt, the largest relative change
    of max|e| over the (iteration, joint) entries above STEP_FLOOR, and the largest absolute
    change over those below it."""
    out = {}
    by = {}
    for exp in step_results.values():
        sc = exp.scenario
        by.setdefault((sc.coordinate, sc.scheme), []).append(exp)
    for (c, scheme), exps in by.items():
        exps.sort(key=lambda x: -x.scenario.dt)
        changes, abs_changes = [], []
        for a, b in zip(exps, exps[1:]):
            if a.status != "ok" or b.status != "ok":
                changes.append(None)
                abs_changes.append(None)
                continue
            ea, eb = a.metric_array("max_abs_e"), b.metric_array("max_abs_e")
            big = eb > STEP_FLOOR
            d = np.abs(ea - eb)
            changes.append(float(np.max(d[big] / eb[big])) if big.any() else 0.0)
            abs_changes.append(float(np.max(d[~big])) if (~big).any() else 0.0)
        rule = [None if a is None else (a < STEP_RULE_REL and b < STEP_RULE_ABS)
                for a, b in zip(changes, abs_changes)]
        out[f"{c} | {scheme}"] = {"dts": [x.scenario.dt for x in exps],
                                  "rule_met": rule,
                                  "status": [x.status for x in exps],
                                  "messages": [x.message for x in exps],
                                  "max_rel_change": changes,
                                  "max_abs_change_small": abs_changes}
    return out


def _write_tables(d: Path, tables: dict) -> None:
    from pinilc.files import atomic_write as _atomic_write

    _atomic_write(d / "measurements.json", json.dumps(tables, indent=1, default=float).encode())


# ---------------------------------------------------------------------------- figures
def make_figures(results: dict, d: Path, workers: int = 1) -> dict[str, list[str]]:
    """Draw and save every figure; returns {name: [file paths]} (in the order below).

    ``workers`` > 1 draws them on a process pool (each figure is drawn and saved alone, so the
    files are the same)."""
    jobs = []  # (name, function of pinilc.output.plots, arguments, keyword arguments)
    for c, exp in results.get("main", {}).items():
        jobs += [(f"fig3_position_errors_{c}", "position_errors", (exp,), {}),
                 (f"fig4_velocity_errors_{c}", "velocity_errors", (exp,), {}),
                 (f"fig5_max_errors_{c}", "max_errors", (exp,), {}),
                 (f"control_input_{c}", "control_input", (exp,), {})]
        if exp.trials[-1].theta is not None:
            jobs.append((f"theta_{c}", "theta_history", (exp,), {}))
    lam = results.get("lambda", {})
    for c in ("screw_angle", "nut_position"):
        sel = {label.split(" | ")[1]: exp for label, exp in lam.items()
               if label.startswith(c + " |")}
        if sel:
            jobs += [(f"fig6_screw_velocity_error_{c}", "screw_errors", (sel,),
                      {"quantity": "edot"}),
                     (f"fig7_screw_angle_error_{c}", "screw_errors", (sel,), {"quantity": "e"})]
    if "steps" in results:
        rows = [r for r in _step_rows(results["steps"]) if r["joint"] > 0
                and r["scheme"] == "implicit"]
        jobs.append(("step_convergence", "step_convergence", (rows,), {}))
    base = results.get("baselines", {})
    for c in ("screw_angle", "direct"):
        sel = {label.split(" | ")[1]: exp for label, exp in base.items()
               if label.startswith(c + " |")}
        if sel:
            jobs.append((f"baselines_{c}", "baselines", (sel,), {}))
    if workers > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as pool:
            drawn = dict(pool.map(_draw, [(d,) + job for job in jobs]))
    else:
        drawn = dict(_draw((d,) + job) for job in jobs)
    return {name: drawn[name] for name, *_ in jobs}


def _draw(job) -> tuple[str, list[str]]:
    """One figure of :func:`make_figures`: drawn, saved, closed."""
    d, name, function, args, kwargs = job
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from pinilc.output import plots

    fig = getattr(plots, function)(*args, **kwargs)
    try:
        return name, [str(p) for p in plots.save_figure(fig, d / name)]
    finally:
        plt.close(fig)
