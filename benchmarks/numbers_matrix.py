"""Every measured array of a matrix of scenarios, written once and compared after a refactor.

The default path's numbers must not move when the code is reshaped. This script runs a matrix
of short experiments that together take every branch of the step (both schemes, both sign
laws, the three joint-1 coordinates, every controller and adaptation, torque limits, the rotor,
the sampled controller with the zero-order hold and the implicit servo law, delay, encoder,
observer, Q-filter, model mismatch, a robot from example-robot-data) on both engines where they
apply, and stores every array of every trial (``Trial`` fields) and every metric.

    python benchmarks/numbers_matrix.py --write before.npz      # on the old code
    python benchmarks/numbers_matrix.py --compare before.npz    # on the new code

``--compare`` prints, per case, the largest relative difference over all arrays (0 means
bit-identical) and exits 1 if any exceeds ``--rtol`` (default 0: bit for bit). ``--only WORD``
runs (and compares) only the cases whose name contains WORD, e.g. ``--only regressor_ilc``.
"""

from __future__ import annotations

import argparse
import fnmatch
import sys
import time

import numpy as np

FIELDS = ("t", "q", "v", "qd", "vd", "e", "edot", "tau", "edot_law", "sigma", "motor_torque",
          "nut_force", "lam", "theta", "max_abs_e", "max_abs_edot", "rms_e", "rms_edot")

SHORT = dict(duration=0.5, dt=5e-5, iterations=3, output_rate=1000.0)


def cases() -> dict[str, dict]:
    """name -> scenario overrides (applied on the paper's scenario with SHORT)."""
    out: dict[str, dict] = {}
    for coord in ("screw_angle", "nut_position", "direct"):
        out[f"paper_{coord}"] = dict(coordinate=coord)
        out[f"tanh_{coord}"] = dict(coordinate=coord, sign="tanh", sign_epsilon=0.01)
        for c in ("pd", "pd_plus", "computed_torque", "arimoto_ilc", "regressor_ilc"):
            out[f"{c}_{coord}"] = dict(coordinate=coord, controller=c)
        out[f"psi_regressor_{coord}"] = dict(coordinate=coord, psi="regressor")
    out["explicit_direct"] = dict(coordinate="direct", scheme="explicit", dt=1e-5)
    out["explicit_nut"] = dict(coordinate="nut_position", scheme="explicit", dt=1e-5)
    for a in ("projection", "leakage", "deadzone"):
        out[f"adapt_{a}"] = dict(adaptation=a, leakage=0.05 if a == "leakage" else 0.0,
                                 deadzone=[1e-3] * 3 if a == "deadzone" else [0.0] * 3,
                                 theta_bound=[2.0] * 5)
        out[f"adapt_{a}_psireg"] = dict(out[f"adapt_{a}"], psi="regressor")
    out["limits"] = dict(torque_limit=[0.05, 2.0, 2.0])
    out["limits_direct"] = dict(coordinate="direct", torque_limit=[20.0, 1.0, 1.0])
    out["rotor"] = dict(rotor_inertia=1e-5)
    out["rotor_limits"] = dict(rotor_inertia=1e-5, torque_limit=[0.05, 0, 0])
    out["lambda_forced"] = dict(lambda_up=0.3064, lambda_down=0.1428)
    out["signed"] = dict(lambda_convention="signed", coordinate="nut_position")
    out["mismatch"] = dict(plant_mass_scale=[1.2, 0.8, 1.2], plant_friction_scale=1.1)
    out["zoh_direct"] = dict(coordinate="direct", control_rate=10000.0)
    out["zoh_screw"] = dict(control_rate=20000.0)
    out["zoh_limits"] = dict(coordinate="direct", control_rate=10000.0,
                             torque_limit=[20.0, 1.0, 1.0])
    out["servo_implicit_screw"] = dict(control_rate=2000.0, servo_law="implicit")
    out["servo_implicit_nut"] = dict(control_rate=2000.0, servo_law="implicit",
                                     coordinate="nut_position")
    out["servo_implicit_direct"] = dict(control_rate=2000.0, servo_law="implicit",
                                        coordinate="direct")
    out["servo_delay"] = dict(control_rate=2000.0, servo_law="implicit", control_delay=2)
    out["servo_observer"] = dict(control_rate=2000.0, servo_law="implicit",
                                 disturbance_observer=0.3, observer_order=1)
    out["servo_encoder"] = dict(control_rate=2000.0, servo_law="implicit",
                                encoder_counts=4096)
    out["servo_qfilter"] = dict(control_rate=2000.0, servo_law="implicit",
                                q_filter_cutoff=50.0)
    out["servo_zoh_delay"] = dict(control_rate=2000.0, control_delay=1, coordinate="direct")
    out["servo_zoh_encoder"] = dict(control_rate=2000.0, encoder_counts=4096,
                                    coordinate="direct")
    out["servo_bandwidth"] = dict(control_rate=2000.0, servo_law="implicit",
                                  servo_bandwidth=[20.0, 5.0, 5.0])
    out["servo_implicit_pd"] = dict(control_rate=2000.0, servo_law="implicit",
                                    controller="pd_plus")
    out["servo_implicit_rileft"] = dict(control_rate=2000.0, servo_law="implicit",
                                        controller="regressor_ilc")
    out["servo_mismatch"] = dict(control_rate=2000.0, servo_law="implicit",
                                 plant_mass_scale=[1.2, 0.8, 1.2])
    return out


def robot_cases() -> dict[str, dict]:
    """Robot runs (Pinocchio engine only), if example-robot-data is installed."""
    base = dict(robot="ur5", duration=0.5, dt=1e-4, iterations=2)
    out = {}
    for c in ("adaptive_ilc", "pd", "pd_plus", "computed_torque", "arimoto_ilc"):
        out[f"ur5_{c}"] = dict(base, controller=c)
    out["ur5_servo"] = dict(base, control_rate=1000.0, servo_law="implicit")
    out["ur5_gear"] = dict(base, gear_ratio=[50.0], gear_rotor_inertia=[1e-5],
                           gear_coulomb=[0.1], gear_viscous=[0.01])
    return out


def run_all(quick: bool = False, only: str | None = None) -> dict[str, np.ndarray]:
    from pinilc.sim.scenario import Scenario
    from pinilc.sim.simulate import run_experiment

    arrays: dict[str, np.ndarray] = {}
    jobs = []
    for name, over in cases().items():
        for engine in ("compiled", "pinocchio"):
            jobs.append((f"{name}/{engine}", dict(SHORT, **over, engine=engine)))
    from pinilc.model.robots import available_robots

    if available_robots().get("ur5") is not None:
        for name, over in robot_cases().items():
            jobs.append((f"{name}/pinocchio", dict(over, engine="pinocchio")))
    else:
        print("example-robot-data missing: robot cases skipped", file=sys.stderr)
    if only is not None:
        jobs = [j for j in jobs if only in j[0].split("/")[0]]
    if quick:
        jobs = jobs[::7]
    if only:
        jobs = [job for job in jobs if fnmatch.fnmatch(job[0], only)]
    t0 = time.perf_counter()
    for key, over in jobs:
        try:
            sc = Scenario.paper().replace(**over)
        except Exception as e:  # a case a scenario refuses is recorded as such
            arrays[f"{key}|refused"] = np.frombuffer(str(e).encode(), dtype=np.uint8)
            continue
        ex = run_experiment(sc)
        arrays[f"{key}|status"] = np.frombuffer(
            (ex.status + "|" + ex.message).encode(), dtype=np.uint8)
        for tr in ex.trials:
            for f in FIELDS:
                v = getattr(tr, f, None)
                if v is not None:
                    arrays[f"{key}|{tr.iteration}|{f}"] = np.asarray(v)
    print(f"{len(jobs)} experiments in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return arrays


def compare(old: dict, new: dict, rtol: float, subset: bool = False) -> int:
    """Print the largest relative difference per case; ``subset``: only the cases run now."""
    cases_seen: dict[str, float] = {}
    bad = 0
    keys = sorted(set(new) if subset else set(old) | set(new))
    for key in keys:
        case = key.split("|")[0]
        if key not in old or key not in new:
            print(f"{key}: only in {'new' if key not in old else 'old'}")
            cases_seen[case] = np.inf
            continue
        a, b = np.asarray(old[key]), np.asarray(new[key])
        if a.dtype == np.uint8:
            d = 0.0 if a.tobytes() == b.tobytes() else np.inf
            if d:
                print(f"{key}: {a.tobytes().decode()!r} -> {b.tobytes().decode()!r}")
        elif a.shape != b.shape:
            d = np.inf
            print(f"{key}: shape {a.shape} -> {b.shape}")
        else:
            same = (a == b) | (np.isnan(a) & np.isnan(b))
            if same.all():
                d = 0.0
            else:
                scale = max(float(np.nanmax(np.abs(a))), 1e-300)
                d = float(np.nanmax(np.abs(a - b))) / scale
                if np.isnan(d):
                    d = np.inf
        cases_seen[case] = max(cases_seen.get(case, 0.0), d)
    for case, d in cases_seen.items():
        flag = "" if d <= rtol else "   <-- differs"
        if d > rtol:
            bad += 1
        print(f"{case:45s} {d:.3g}{flag}")
    print(f"{len(cases_seen)} cases, {bad} beyond rtol {rtol:g}")
    return 1 if bad else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", metavar="NPZ")
    g.add_argument("--compare", metavar="NPZ")
    ap.add_argument("--rtol", type=float, default=0.0)
    ap.add_argument("--quick", action="store_true", help="every 7th case only")
    ap.add_argument("--only", metavar="GLOB", help="the cases matching GLOB (e.g. '*/compiled')")
    a = ap.parse_args(argv)
    arrays = run_all(a.quick, a.only)
    if a.write:
        np.savez_compressed(a.write, **arrays)
        print(f"wrote {a.write} ({len(arrays)} arrays)")
        return 0
    with np.load(a.compare) as f:
        old = {k: f[k] for k in f.files}
    return compare(old, arrays, a.rtol, subset=bool(a.only or a.quick))


if __name__ == "__main__":
    sys.exit(main())
