"""The learning controller and a real-time plant in two processes over a local socket, as a
robot and its driver are.

The plant process steps MuJoCo (``mujoco.mj_step`` on the scenario's true plant,
``MujocoPlant.from_scenario(...).model``) in wall-clock real time: at every tick t_j = t_0 + j T
(T = 1 / rate, the controller's period; it sleeps until the tick) it sends (j, t_j, q, v)
to the controller process, waits for the command of sample j until the deadline
t_j + budget T, applies the last command received by then (the previous one, held, when
sample j's is missing: a deadline miss), and integrates the period (T / dt steps of
``mj_step``). The controller process runs :class:`pinilc.ServoController` (``on_fault =
"hold"``): per sample message one ``step``, its command sent back at once; a sample already
superseded by a newer one in the socket is skipped (the controller counts it as missed; its
row keeps the previous memory). A tick the plant wakes up for late is taken at once (the
simulated time stays on the grid; its deadline stays t_j + budget T). Before the first
trial the controller takes one step outside any trial (``abort_trial`` after it: nothing
learned), so that loading its compiled sample does not fall inside a trial.

Messages are fixed-size little-endian records (``struct`` header + float64 vectors) on a
``socket.socketpair`` (AF_UNIX, stream) whose one end the controller process inherits:

* plant -> controller, ``<iid`` (kind, j, t) + q (n) + v (n): kind START (j = trial),
  SAMPLE, END (j = trial), QUIT;
* controller -> plant, ``<iiiiid`` (kind, j, a, b, c, sent) + n values: READY (trial started),
  COMMAND (j, the command u; ``sent`` = the controller's ``time.monotonic()`` when sending),
  REPORT (j = iteration, a = samples computed, b = samples missed, c = faults; max|e| per
  joint).

Per trial it reports: the deadline misses (count) and the worst lateness (the controller's send
time minus the deadline, over every command; negative: the smallest margin), the worst
wake-up lateness of the plant's ticks, the median and worst round trip (state sent -> command
received), the max|e_j| per joint at the ticks (q_d(t_j) - q, measured by the plant) and the
controller's own report. Options::

    python benchmarks/two_process_loop.py [--robot ur5|panda|paper] [--trials 3]
        [--duration 1.0] [--rate 1000] [--dt 1e-4] [--budget 0.5] [--mass-scale 1.0]
        [--json]

``--robot paper`` is the paper's arm in the coordinate ``direct`` (the nut force is the
command: ``mj_step`` alone has no screw law). ``--json`` prints one JSON object instead of the
table. Timing depends on the machine: nothing here is a real-time guarantee.

From Python (the script's folder on ``sys.path``, as ``notebooks/09_two_process_loop.ipynb``
does): ``args = parse([...])`` with the options above, ``report = run(args,
scenario_of(args))`` (the dict ``--json`` prints) and ``print(table(report))``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import select
import socket
import struct
import subprocess
import sys
import time

import numpy as np

START, SAMPLE, END, QUIT = 1, 2, 3, 4
READY, COMMAND, REPORT = 11, 12, 13
TO_CONTROLLER = struct.Struct("<iid")
TO_PLANT = struct.Struct("<iiiiid")
#: the wait for the controller's start of a trial (its first one may build its engine)
START_TIMEOUT = 900.0
#: the first tick after the controller is ready [s]
FIRST_TICK = 0.02


def scenario_of(args):
    """The scenario both processes build from the options."""
    from pinilc.sim.scenario import Scenario

    keys = dict(control_rate=float(args.rate), dt=float(args.dt), duration=float(args.duration),
                iterations=int(args.trials), servo_law="implicit", disturbance_amplitude=0.0,
                plant="mujoco", plant_mass_scale=[float(args.mass_scale)])
    if args.robot == "paper":
        keys.update(robot="paper", coordinate="direct")
    else:
        keys.update(robot=args.robot)
    return Scenario.paper().replace(**keys)


def recv_exact(sock, size: int) -> bytes:
    """``size`` bytes from the stream; EOFError when the other end closed."""
    buf = bytearray(size)
    view = memoryview(buf)
    got = 0
    while got < size:
        k = sock.recv_into(view[got:], size - got)
        if k == 0:
            raise EOFError("the other process closed the socket")
        got += k
    return bytes(buf)


# ---------------------------------------------------------------------------- the controller
def controller_main(args) -> int:
    from pinilc.sim.runtime.controller import ServoController

    sock = socket.socket(fileno=int(args.fd))
    ctrl = ServoController.from_scenario(scenario_of(args), on_fault="hold")
    n = ctrl.n
    size = TO_CONTROLLER.size + 16 * n
    out = np.zeros(n)

    def send(kind, j, a=0, b=0, c=0, values=out):
        sock.sendall(TO_PLANT.pack(kind, j, a, b, c, time.monotonic())
                     + np.ascontiguousarray(values, dtype="<f8").tobytes())

    pending, warm = None, True
    try:
        while True:
            msg = pending if pending is not None else recv_exact(sock, size)
            pending = None
            kind, j, t = TO_CONTROLLER.unpack_from(msg)
            if kind == SAMPLE:
                # a newer sample already waiting supersedes this one (the controller is late)
                while select.select([sock], [], [], 0.0)[0]:
                    newer = recv_exact(sock, size)
                    if TO_CONTROLLER.unpack_from(newer)[0] != SAMPLE:
                        pending = newer
                        break
                    msg = newer
                    kind, j, t = TO_CONTROLLER.unpack_from(msg)
                x = np.frombuffer(msg, dtype="<f8", offset=TO_CONTROLLER.size)
                send(COMMAND, j, values=ctrl.step(t, x[:n], x[n:]))
            elif kind == START:
                if warm:  # the first step loads the compiled sample (0.27 s measured here)
                    ctrl.start_trial()
                    ctrl.step(0.0, *ctrl.desired(0.0)[:2])
                    ctrl.abort_trial()
                    warm = False
                ctrl.start_trial()
                send(READY, j)
            elif kind == END:
                report = ctrl.end_trial()
                send(REPORT, report.iteration, report.samples, report.missed,
                     len(report.faults), report.max_abs_e_samples)
            elif kind == QUIT:
                return 0
    except EOFError:
        return 1
    finally:
        sock.close()


# ---------------------------------------------------------------------------- the plant
class Plant:
    """The scenario's true plant as an MjModel, read and driven through pinilc's joint order
    (each joint found by name)."""

    def __init__(self, scenario):
        import mujoco

        from pinilc.sim.plants.build import build_plant
        from pinilc.sim.plants.mujoco_plant import MujocoPlant
        from pinilc.sim.trajectories.motion import trajectory_of

        self.mujoco = mujoco
        self.model = MujocoPlant.from_scenario(scenario).model
        self.data = mujoco.MjData(self.model)
        plant = build_plant(scenario)
        names = plant.arm.joint_names
        self.n = len(names)
        self.qadr = np.array([self.model.joint(name).qposadr[0] for name in names])
        self.dadr = np.array([self.model.joint(name).dofadr[0] for name in names])
        self.trajectory = trajectory_of(scenario, plant)
        # the controller's grid (pinilc.ServoController: hold = round(1 / (rate dt)))
        self.steps = max(1, round(1.0 / (scenario.control_rate * self.model.opt.timestep)))
        self.period = self.steps * float(self.model.opt.timestep)
        self.samples = -(-scenario.n_steps // self.steps)

    def desired(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        ta = np.array([t])
        return self.trajectory.position(ta)[0], self.trajectory.velocity(ta)[0]

    def reset(self) -> None:
        m, d = self.model, self.data
        self.mujoco.mj_resetData(m, d)
        q0, v0 = self.desired(0.0)
        d.qpos[self.qadr] = q0
        d.qvel[self.dadr] = v0
        self.mujoco.mj_forward(m, d)

    def advance(self, u) -> None:
        d = self.data
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[self.dadr] = u
        step, m = self.mujoco.mj_step, self.model
        for _ in range(self.steps):
            step(m, d)

    @property
    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.data.qpos[self.qadr].copy(), self.data.qvel[self.dadr].copy()


def run(args, scenario) -> dict:
    """Both processes, every trial of ``scenario`` (:func:`scenario_of` the options): the
    report as a dict (see the module docstring)."""
    mine, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
    cmd = [sys.executable, os.path.abspath(__file__), "--role", "controller",
           "--fd", str(theirs.fileno()), "--robot", args.robot, "--trials", str(args.trials),
           "--duration", repr(float(args.duration)), "--rate", repr(float(args.rate)),
           "--dt", repr(float(args.dt)), "--mass-scale", repr(float(args.mass_scale))]
    child = subprocess.Popen(cmd, pass_fds=(theirs.fileno(),))
    theirs.close()
    try:
        plant = Plant(scenario)
        trials = [_trial(mine, plant, args, i) for i in range(1, int(args.trials) + 1)]
        mine.sendall(TO_CONTROLLER.pack(QUIT, 0, 0.0) + bytes(16 * plant.n))
        code = child.wait(timeout=60.0)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        mine.close()
    return dict(robot=args.robot, rate_hz=float(args.rate), period_s=1.0 / float(args.rate),
                duration_s=float(args.duration), budget=float(args.budget),
                plant_steps_per_period=plant.steps, controller_exit=code, trials=trials)


def _read_reply(sock, n, timeout):
    """One message of the controller (kind, j, a, b, c, sent, values), or None on timeout."""
    if not select.select([sock], [], [], max(0.0, timeout))[0]:
        return None
    msg = recv_exact(sock, TO_PLANT.size + 8 * n)
    return (*TO_PLANT.unpack_from(msg),
            np.frombuffer(msg, dtype="<f8", offset=TO_PLANT.size).copy())


def _until(sock, n, kind, timeout, other=None):
    """The controller's next message of ``kind``; the messages before it handed to ``other``
    (late commands)."""
    while True:
        reply = _read_reply(sock, n, timeout)
        if reply is None:
            raise TimeoutError(f"no reply from the controller within {timeout:g} s")
        if reply[0] == kind:
            return reply
        if other is not None and reply[0] == COMMAND:
            other(reply)


def _trial(sock, plant, args, trial: int) -> dict:
    n = plant.n
    T, samples = plant.period, plant.samples
    budget = float(args.budget) * T
    pad = bytes(16 * n)
    plant.reset()
    sock.sendall(TO_CONTROLLER.pack(START, trial, 0.0) + pad)
    _until(sock, n, READY, START_TIMEOUT)
    u = np.zeros(n)
    misses, lateness, wake, trips = 0, -math.inf, 0.0, []
    max_e = np.zeros(n)
    t0 = time.monotonic() + FIRST_TICK

    def take(reply):
        nonlocal u, lateness
        _, k, _, _, _, sent, values = reply
        lateness = max(lateness, sent - (t0 + k * T + budget))
        u = values
        return k

    for j in range(samples):
        tick = t0 + j * T
        now = time.monotonic()
        if tick > now:
            time.sleep(tick - now)
        woke = time.monotonic()
        wake = max(wake, woke - tick)
        q, v = plant.state
        qd, _ = plant.desired(j * T)
        np.maximum(max_e, np.abs(qd - q), out=max_e)
        sent = time.monotonic()
        sock.sendall(TO_CONTROLLER.pack(SAMPLE, j, j * T) + q.astype("<f8").tobytes()
                     + v.astype("<f8").tobytes())
        deadline = tick + budget
        got = False
        while not got:
            reply = _read_reply(sock, n, deadline - time.monotonic())
            if reply is None:
                break
            got = take(reply) == j
        if got:
            trips.append(time.monotonic() - sent)
        else:
            misses += 1
        plant.advance(u)
    sock.sendall(TO_CONTROLLER.pack(END, trial, 0.0) + pad)
    # the commands still on their way (after their deadline) count in the lateness
    _, iteration, computed, skipped, faults, _, ctrl_e = _until(sock, n, REPORT, 60.0, take)
    return dict(trial=trial, samples=samples, misses=misses, worst_lateness_s=lateness,
                worst_wake_s=wake, round_trip_median_s=float(np.median(trips)) if trips
                else math.nan, round_trip_max_s=max(trips, default=math.nan),
                max_abs_e=max_e.tolist(), controller=dict(
                    iteration=iteration, samples=computed, missed=skipped, faults=faults,
                    max_abs_e=ctrl_e.tolist()))


# ---------------------------------------------------------------------------- the command line
def table(report) -> str:
    """The report of :func:`run` as the lines the command line prints."""
    ms = 1e3
    lines = [f"{report['robot']} at {report['rate_hz']:g} Hz, {report['duration_s']:g} s "
             f"trials, deadline {report['budget']:g} T after each tick, "
             f"{report['plant_steps_per_period']} mj_step per period"]
    for tr in report["trials"]:
        c = tr["controller"]
        lines.append(
            f"trial {tr['trial']}: {tr['samples']} samples, {tr['misses']} deadline misses, "
            f"worst lateness {tr['worst_lateness_s'] * ms:+.3f} ms, worst wake-up "
            f"{tr['worst_wake_s'] * ms:.3f} ms, round trip median "
            f"{tr['round_trip_median_s'] * ms:.3f} ms / max {tr['round_trip_max_s'] * ms:.3f} ms;"
            f" controller: {c['samples']} computed, {c['missed']} skipped, {c['faults']} "
            "faults")
        lines.append("  max|e_j| [rad or m]: " + " ".join(f"{x:.3e}" for x in tr["max_abs_e"]))
    return "\n".join(lines)


def parse(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robot", default="ur5", help="ur5, panda, ... or paper (in "
                        "'direct'); default ur5")
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--duration", type=float, default=1.0, help="of a trial [s]")
    parser.add_argument("--rate", type=float, default=1000.0, help="control rate [Hz]")
    parser.add_argument("--dt", type=float, default=1e-4, help="MuJoCo's time step [s]")
    parser.add_argument("--budget", type=float, default=0.5,
                        help="the command's deadline after each tick, in periods (0, 1)")
    parser.add_argument("--mass-scale", type=float, default=1.0,
                        help="the plant's masses over the controller's model's")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--role", default="plant", choices=("plant", "controller"),
                        help=argparse.SUPPRESS)
    parser.add_argument("--fd", type=int, default=-1, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.trials < 1 or not args.duration > 0 or not args.rate > 0 or not args.dt > 0:
        parser.error("--trials, --duration, --rate and --dt must be positive")
    if not 0.0 < args.budget < 1.0:
        parser.error("--budget must lie in (0, 1) periods")
    return args


def main(argv=None) -> int:
    args = parse(argv)
    if args.role == "controller":
        return controller_main(args)
    from pinilc.errors import PinilcError

    try:
        scenario = scenario_of(args)
    except PinilcError as e:  # refused: nothing run
        print(f"two_process_loop: {e}", file=sys.stderr)
        return 2
    try:
        report = run(args, scenario)
    except (PinilcError, TimeoutError, EOFError, OSError) as e:
        print(f"two_process_loop: {e}", file=sys.stderr)
        return 1
    print(json.dumps(report) if args.json else table(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
