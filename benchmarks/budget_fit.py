"""The per-step costs behind ``pinilc.sim.budget``'s run-time estimate, measured in one run.

For each robot and law: CPU time per step of the Pinocchio engine (3 trials minus 1, so the
setup cancels) beside a bare ``pin.aba`` on the same robot, measured in the same process (the
ratio step / aba says how loaded the machine was). The budget's coefficients
(``budget.PINOCCHIO_STEP_FIT``) are seconds fitted to these per-step times. Prints a markdown
table with measured / estimated for each case.

    python benchmarks/budget_fit.py [--robots paper,ur5,panda] [--laws pd,computed_torque,...]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

LAWS = ("pd", "computed_torque", "regressor_ilc", "adaptive_ilc", "adaptive_ilc_regressor")


def scenario(robot: str, law: str, iterations: int):
    from pinilc.sim.scenario import Scenario

    kw = dict(controller=law, disturbance_amplitude=0.0, output_rate=100.0, engine="pinocchio",
              iterations=iterations, duration=0.5)
    if robot == "paper":
        kw["dt"] = 5e-5
    else:
        kw.update(robot=robot, dt=1e-3, duration=2.0)
    return Scenario.paper().replace(**kw)


def measure(robot: str, law: str) -> tuple[float, float, float]:
    """(measured s/step, estimated s/step, bare aba s) on ``robot`` with ``law``."""
    from pinilc.errors import ScenarioError
    from pinilc.sim import budget
    from pinilc.sim.simulate import run_experiment

    try:
        sc = scenario(robot, law, 1)
    except ScenarioError as exc:  # a law that does not run on this robot
        raise LookupError(str(exc)) from None
    run_experiment(sc.replace(duration=sc.duration / 10))  # the engine loaded
    cpu = {}
    for it in (1, 3):
        t0 = time.process_time()
        exp = run_experiment(sc.replace(iterations=it))
        cpu[it] = time.process_time() - t0
        if not exp.ok:
            raise LookupError(f"{robot} {law}: {exp.trials[-1].status}")
    per_step = (cpu[3] - cpu[1]) / (2 * sc.n_steps)
    return per_step, budget.step_seconds(sc, "pinocchio"), aba_seconds(sc)


def aba_seconds(scenario, calls: int = 2000, batches: int = 5) -> float:
    """[s] CPU time of one bare ``pin.aba`` on ``scenario``'s robot: best of ``batches``."""
    import pinocchio as pin

    model = scenario.load_robot().model
    data = model.createData()
    rng = np.random.default_rng(0)
    q, v, tau = pin.neutral(model), rng.standard_normal(model.nv), rng.standard_normal(model.nv)
    best = np.inf
    for _ in range(batches):
        t0 = time.process_time()
        for _ in range(calls):
            pin.aba(model, data, q, v, tau)
        best = min(best, (time.process_time() - t0) / calls)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", default="paper,ur5,panda")
    ap.add_argument("--laws", default=",".join(LAWS))
    args = ap.parse_args(argv)
    print("| robot | law | measured us/step | x aba | estimated us/step | measured / estimated |")
    print("|---|---|---|---|---|---|")
    ratios = []
    for robot in args.robots.split(","):
        for law in args.laws.split(","):
            try:
                got, est, aba = measure(robot, law)
            except LookupError as exc:
                print(f"| {robot} | {law} | not run: {exc} | | | |")
                continue
            ratios.append(got / est)
            print(f"| {robot} | {law} | {got * 1e6:.2f} | {got / aba:.2f} | {est * 1e6:.2f} "
                  f"| {got / est:.2f} |")
            sys.stdout.flush()
    if ratios:
        print(f"\nmeasured / estimated: {min(ratios):.2f} to {max(ratios):.2f} "
              f"(geometric mean {np.exp(np.mean(np.log(ratios))):.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
