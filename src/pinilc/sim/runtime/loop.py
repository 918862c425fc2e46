"""The outer servo loop: a :class:`~pinilc.sim.runtime.controller.ServoController` driving a
plant it does not own, trial after trial, into an
:class:`~pinilc.sim.results.experiment.Experiment`.

:class:`BuiltinPlant` is pinilc's own plant stepped from Python: the engine's compiled
``plant_advance`` (:mod:`pinilc.sim.engines.kernel`), the very function the simulator's sampled
regime runs between samples, with the plant's state, metrics and records. So
:func:`run_loop` with a ``BuiltinPlant`` reproduces :func:`pinilc.sim.simulate.run_experiment`
on the same scenario bit for bit (tested): the controller and the plant are each defined once.

Any object with ``reset(q, v, disturbance)``, ``advance(u, steps)``, ``t``, ``q``, ``v`` (and
optionally ``nut_force``, ``lam``, ``timestep``) is a plant for :func:`run_loop`, e.g.
:class:`pinilc.sim.plants.mujoco_plant.MujocoPlant`. For such a plant the trial's arrays are the
controller's samples (one row per control period) and its metrics are over those samples
(:func:`pinilc.sim.results.experiment.trial_metrics`).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from pinilc import status
from pinilc.errors import SimulationError
from pinilc.sim.disturbance import draw_amplitudes
from pinilc.sim.results.experiment import Experiment, Trial, trial_metrics
from pinilc.sim.runtime.controller import ControllerFault
from pinilc.sim.runtime.entries import array_entries
from pinilc.sim.setup import prepare


class BuiltinPlant:
    """pinilc's own plant of a scenario (its true robot, screw and mismatch), stepped from
    Python under a held command: ``reset``, then ``advance(u, steps)`` per control period."""

    def __init__(self, scenario):
        run = prepare(scenario, role="plant")  # at its control rate (1 / dt when it has none)
        self.scenario = run.scenario
        self.engine = run.engine
        self._module = run.module
        self._setup = setup = run.trial
        self.plant = run.plant
        self.n = setup.n
        self.timestep = float(run.scenario.dt)
        self._callback = None
        if run.engine == "pinocchio":
            import weakref

            self._callback = weakref.finalize(self, run.open_dynamics().close)
        self._W = setup.work
        self._entries = array_entries(self._module)
        self._mem = np.zeros((1, 1))
        self.reset()

    @classmethod
    def from_scenario(cls, scenario) -> BuiltinPlant:
        return cls(scenario)

    def reset(self, q=None, v=None, disturbance: float = 0.0) -> None:
        """Start a trial at t = 0 from the desired state q_d(0), q'_d(0) (or the given one),
        with the disturbance amplitude d_m of eq. (6)."""
        s = self._setup
        self._entries["plant_start"](s.settings.buffer, self._W.buffer, s.table)
        if q is not None:
            self._W.law.q[:] = q
        if v is not None:
            self._W.law.v[:] = v
        self._dm = float(disturbance)
        self._k = 0
        self._k_out = 0
        self._status = status.OK
        self._bad = -1
        self._rec, self._theta = s.new_records()

    @property
    def t(self) -> float:
        return self._k * self.timestep

    @property
    def q(self) -> np.ndarray:
        return self._W.law.q.copy()

    @property
    def v(self) -> np.ndarray:
        return self._W.law.v.copy()

    @property
    def ok(self) -> bool:
        return self._status == status.OK

    def advance(self, u, steps: int, *, w=None, sigma=None, k_ctrl=None, memory=None) -> int:
        """Hold the command ``u`` for ``steps`` plant steps (recorded with the controller's
        ``w``, ``sigma``, the sample's step ``k_ctrl`` and its ``memory`` when given). Returns
        the status (:mod:`pinilc.status`); a plant that left its bounds stays stopped."""
        if self._status != status.OK:
            return self._status
        s = self._setup
        W = self._W
        W.u_hold[:] = u
        W.w_hold[:] = np.nan if w is None else w
        W.sig_hold[:] = np.nan if sigma is None else sigma
        W.diag.k_ctrl = self._k if k_ctrl is None else k_ctrl
        steps = min(int(steps), s.n_steps - self._k)
        mem = self._mem if memory is None else memory
        code, done, k_out, bad = self._entries["plant_advance"](
            s.settings.buffer, W.buffer, s.nominal_arrays.buffer, s.table, s.par, self._k,
            steps, self._dm, self._rec, self._theta, mem, self._k_out,
            bool(s.records_theta and memory is not None))
        self._k += int(done)
        self._k_out = int(k_out)
        self._status, self._bad = int(code), int(bad)
        return self._status

    def trial(self, iteration: int) -> Trial:
        """The finished trial as the simulator records it (arrays at the output rate, metrics
        over every plant step)."""
        s = self._setup
        self._entries["plant_finish"](s.settings.buffer, self._W.buffer, self._status,
                                      self._k)
        k_fail = -1 if self._status == status.OK else (
            self._k - 1 if self._bad >= 0 else self._k)
        return s.trial(iteration, self._dm, (self._status, self._k, self._k_out, k_fail,
                                             self._bad), self._rec, self._theta)


def run_loop(controller, plant, iterations: int | None = None, *, progress=None) -> Experiment:
    """Run ``iterations`` trials (default: the scenario's) of ``controller`` (a
    :class:`~pinilc.sim.runtime.controller.ServoController`) on ``plant``: per control period
    ``u = controller.step(t, q, v)`` and ``plant.advance(u, steps)``; after each trial
    ``controller.end_trial()``. The disturbance amplitudes are the scenario's seeded draws.
    Returns the :class:`~pinilc.sim.results.experiment.Experiment` (``plant`` names what simulated
    the plant: the engine of a :class:`BuiltinPlant`, else the plant's ``name``; ``engine`` is the
    controller's)."""
    t0 = time.perf_counter()
    sc = controller.scenario
    iterations = sc.iterations if iterations is None else int(iterations)
    amps = draw_amplitudes(iterations, sc.disturbance_amplitude, sc.seed)
    builtin = isinstance(plant, BuiltinPlant)
    ts = float(getattr(plant, "timestep", sc.dt))
    per = max(1, int(round(controller.period / ts)))
    X = controller._X
    hold = controller.hold
    trials, st, msg = [], "ok", ""
    for i in range(1, iterations + 1):
        if progress is not None:
            progress(i, 0.0)
        dm = float(amps[i - 1])
        q0, v0, _ = controller.desired(0.0)
        plant.reset(q0, v0, disturbance=dm)
        controller.start_trial()
        log = _Log(controller, plant)
        code = status.OK
        fault = ""
        for j in range(controller.samples):
            t = j * controller.period
            q, v = plant.q, plant.v
            try:
                u = controller.step(t, q, v)
            except ControllerFault as e:  # the plant left what the controller accepts
                code, fault = status.LEFT_BOUNDS, f"iteration {i}: {e}"
                break
            if builtin:
                code = plant.advance(u, hold, w=X.w_hold, sigma=X.sig_hold, k_ctrl=j * hold,
                                     memory=controller.law.mem)
            else:
                log.add(t, q, v, u, X)
                try:
                    plant.advance(u, per)
                except SimulationError as e:  # the plant's own simulator gave up
                    code, fault = status.LEFT_BOUNDS, f"iteration {i}: {e}"
                    break
            if code != status.OK:
                break
        if builtin:
            tr = plant.trial(i)
        else:
            tr = log.trial(i, dm, code)
        if fault:
            tr = dataclasses.replace(tr, status="diverged", message=fault)
        trials.append(tr)
        if progress is not None:
            progress(i, 1.0)
        if not tr.ok:
            controller.abort_trial()
            st, msg = tr.status, tr.message
            break
        controller.end_trial()
    name = plant.engine if builtin else getattr(plant, "name", type(plant).__name__)
    return Experiment(scenario=sc, trials=trials, status=st, message=msg, seed=sc.seed,
                      wall_time=time.perf_counter() - t0, engine=controller.engine, plant=name)


class _Log:
    """The samples of a trial on a plant that records nothing itself."""

    def __init__(self, controller, plant):
        self.ctrl = controller
        self.plant = plant
        self.rows = []

    def add(self, t, q, v, u, X):
        qd, vd, _ = self.ctrl.desired(t)
        self.rows.append((t, q, v, qd, vd, u, X.w_hold.copy(), X.sig_hold.copy(),
                          float(getattr(self.plant, "nut_force", np.nan)),
                          float(getattr(self.plant, "lam", np.nan))))

    def trial(self, iteration, dm, code) -> Trial:
        rows = self.rows
        n = self.ctrl.n
        t = np.array([r[0] for r in rows])

        def col(i):
            return np.array([r[i] for r in rows]).reshape(len(rows), n)

        q, v, qd, vd, u, w, sg = (col(i) for i in range(1, 8))
        e, ed = qd - q, vd - v
        tj = self.ctrl.nominal.tj
        screw = tj >= 0 and self.ctrl.nominal.transmission
        ok = code == status.OK
        return Trial(iteration=iteration, t=t, q=q, v=v, qd=qd, vd=vd, e=e, edot=ed, tau=u,
                     edot_law=w, sigma=sg,
                     motor_torque=u[:, tj].copy() if screw else np.full(len(rows), np.nan),
                     nut_force=np.array([r[8] for r in rows]),
                     lam=np.array([r[9] for r in rows]), theta=None,
                     disturbance_amplitude=dm, **trial_metrics(e, ed),
                     status="ok" if ok else "diverged",
                     message="" if ok else f"iteration {iteration}: the plant's state is not "
                     "finite", steps=len(rows))


__all__ = ["BuiltinPlant", "run_loop"]
