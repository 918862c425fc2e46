"""Rules between scenario keys (beyond each key's own :class:`~pinilc.sim.scenario.keys.KeySpec`).

:func:`check_steps`: ``dt`` divides ``duration``, ``1/output_rate`` is a multiple of ``dt``, at
least 2 output samples. :func:`check_extensions`: the settings beyond the paper (all off by
default) are consistent (the control period 1/control_rate a whole number of steps dt and at
most the duration; the cutoffs and frequencies at most the Nyquist rate of the controller's
grid, :func:`check_rates`), and a key that does not apply to the chosen controller or plant is
refused with the reason, never ignored (:func:`check_law_tables`: a key written in the table of
another law than the controller's). The robot's rules are in
:mod:`pinilc.sim.scenario.robot`. Each function takes the scenario and raises
:class:`~pinilc.errors.ScenarioError` naming the key.
"""

from __future__ import annotations

import math

from pinilc.control import CONTROLLERS
from pinilc.errors import InvalidParameterError, ScenarioError
from pinilc.sim.scenario.tables import LAW_TABLES, SCENARIO_KEYS

#: Relative tolerance of the "integer number of steps" checks (duration/dt, output interval/dt).
STEP_TOLERANCE = 1e-9

#: The controllers whose theta update the key ``adaptation`` chooses (eq. (7) and its
#: regressor form): those of the registry that declare ``adapts_theta``.
ADAPTIVE_CONTROLLERS = tuple(n for n, c in CONTROLLERS.items() if c.adapts_theta)


def steps_per_period(s, key: str, rate: float, allowed: str) -> int:
    """k = 1 / (rate dt) when it is an integer >= 1 (within STEP_TOLERANCE), else a
    ScenarioError naming ``key`` (``allowed`` is formatted with ``dt`` and ``m``)."""
    prod = rate * s.dt
    m = 1.0 / prod if prod > 0.0 else math.inf  # underflow of rate dt
    if not m <= MAX_STEPS:
        raise ScenarioError(key, rate, allowed.format(dt=s.dt, m=m))
    k = round(m)
    if k < 1 or abs(m - k) > STEP_TOLERANCE * k:
        raise ScenarioError(key, rate, allowed.format(dt=s.dt, m=m))
    return k


#: the most steps per trial: float64 counts k dt exactly up to 2^53 (int64 holds 2^63)
MAX_STEPS = 2 ** 53


def check_steps(s) -> None:
    """dt divides duration, 1/output_rate is a multiple of dt, >= 2 output samples, at most
    :data:`MAX_STEPS` steps per trial."""
    n = s.duration / s.dt
    if not n <= MAX_STEPS:  # also inf
        raise ScenarioError("dt", s.dt, f"a step giving at most 2^53 = {MAX_STEPS} steps per "
                            f"trial (duration/dt = {n:g}); the kernels count steps as integers "
                            "and time as k dt in float64, exact only up to 2^53")
    n_int = round(n)
    if n < 10.0 * (1.0 - STEP_TOLERANCE):
        raise ScenarioError("dt", s.dt, f"a step <= duration/10 = {s.duration / 10!r} s "
                            f"(duration = {s.duration!r} s)")
    if abs(n - n_int) > STEP_TOLERANCE * n_int:
        raise ScenarioError("dt", s.dt,
                            f"a step dividing duration = {s.duration!r} s into an integer "
                            f"number of steps (duration/dt = {n!r})")
    stride = steps_per_period(
        s, "output_rate", s.output_rate,
        "a rate [Hz] whose interval 1/output_rate is an integer multiple of dt = {dt!r} s, "
        "i.e. 1/(dt k) for an integer k >= 1 (here 1/(output_rate dt) = {m!r})")
    if stride >= n_int:
        # Output interval shorter than the trial, so that a grid of samples at t = k/rate,
        # with or without t = duration, holds at least 2 samples.
        raise ScenarioError("output_rate", s.output_rate,
                            f"a rate giving at least 2 output samples in duration = "
                            f"{s.duration!r} s, i.e. > 1/duration = "
                            f"{1.0 / s.duration!r} Hz")


def check_models(s) -> None:
    """The [arm] and [screw] keys build valid parameters (the screw does not jam)."""
    for build in (s.arm_parameters, s.screw):
        try:
            build()
        except ScenarioError:
            raise
        except InvalidParameterError as e:
            raise ScenarioError(e.name, e.value, e.allowed) from e


def check_extensions(s) -> None:
    """Cross-key rules of the settings beyond the paper (all off by default)."""
    if s.control_rate is not None:
        n = round(s.duration / s.dt)
        allowed = (f"a rate [Hz] whose period 1/control_rate is a whole number of steps "
                   f"dt = {s.dt!r} s and at most the trial's duration = {s.duration!r} s: "
                   f"1/(control_rate dt) an integer in 1..{n}, so {1.0 / s.duration:.9g} Hz "
                   f"<= control_rate <= {1.0 / s.dt:.9g} Hz"
                   " (here 1/(control_rate dt) = {m!r}), or none")
        k = steps_per_period(s, "control_rate", s.control_rate, allowed)
        if k > n:
            raise ScenarioError("control_rate", s.control_rate,
                                allowed.format(m=1.0 / (s.control_rate * s.dt)))
        samples = -(-n // k)  # the sampled controller's samples per trial
        if s.control_delay >= samples:
            most = min(int(SCENARIO_KEYS["control_delay"].high), samples - 1)
            raise ScenarioError("control_delay", s.control_delay,
                                f"an integer in 0..{most} [samples]: fewer samples than a "
                                f"trial has ({samples} at control_rate = {s.control_rate!r} "
                                f"Hz over duration = {s.duration!r} s), so that a command "
                                "computed in the trial is applied in it")
    check_rates(s)
    if s.control_rate is None:
        for key, off in (("servo_law", "zoh"), ("control_delay", 0),
                         ("encoder_counts", 0)):
            if getattr(s, key) != off:
                raise ScenarioError(key, getattr(s, key),
                                    f"{off!r} without a control_rate (the setting belongs "
                                    "to the sampled-data controller; set control_rate)")
    if s.learned_feedforward == "model" and s.control_rate is None:
        raise ScenarioError("learned_feedforward", s.learned_feedforward,
                            "'off' or 'auto' without a control_rate (it learns on the sampled "
                            "controller's grid; set control_rate, e.g. 1/dt for every step)")
    if s.disturbance_observer > 0.0 and (s.control_rate is None
                                         or s.servo_law != "implicit"):
        raise ScenarioError("disturbance_observer", s.disturbance_observer,
                            "0 unless servo_law = 'implicit' with a control_rate (the "
                            "estimate is the implicit law's prediction error)")
    if s.rotor_inertia > 0.0 and s.coordinate == "direct":
        raise ScenarioError("rotor_inertia", s.rotor_inertia,
                            "0 in coordinate 'direct' (the nut force is the input there: no "
                            "motor is modelled); use screw_angle or nut_position")
    if s.plant_friction_scale != 1.0 and (s.lambda_up is not None
                                          or s.lambda_down is not None):
        raise ScenarioError("plant_friction_scale", s.plant_friction_scale,
                            "1 when lambda_up or lambda_down is set (the overrides fix "
                            "Lambda, so a friction perturbation would have no effect)")


def control_period(s) -> float:
    """The grid T [s] the controller runs on: 1/control_rate as a whole number of steps dt,
    or dt under continuous control (no control_rate)."""
    if s.control_rate is None:
        return s.dt
    return round(1.0 / (s.control_rate * s.dt)) * s.dt


def check_rates(s) -> None:
    """The cutoffs and frequencies at most the Nyquist rate 1/(2 T) of the controller's grid T
    (:func:`control_period`): ``q_filter_cutoff`` (the learning memory on the samples),
    ``feedforward_cutoff`` (where the learned feedforward is on), ``servo_bandwidth`` and
    ``trajectory_frequency`` (q_d as the controller samples it)."""
    period = control_period(s)
    nyquist = 0.5 / period
    grid = (f"the Nyquist rate 1/(2 T) = {nyquist:.9g} Hz of the controller's grid, T = "
            + (f"1/control_rate = {period:.9g} s" if s.control_rate is not None
               else f"dt = {period:.9g} s (continuous control)"))
    ff_on = s.learned_feedforward == "model" or (
        s.learned_feedforward == "auto" and s.control_rate is not None and not s.paper_robot)
    for key, what, on in (("q_filter_cutoff", "0 (no filter) or a cutoff [Hz]", True),
                          ("feedforward_cutoff", "0 (no filter) or a cutoff [Hz]", ff_on)):
        value = getattr(s, key)
        if on and value > nyquist:
            raise ScenarioError(key, value, f"{what} at most {grid}")
    for key, what in (("servo_bandwidth", "per joint 0 (use kp, kd) or a bandwidth [Hz]"),
                      ("trajectory_frequency", "frequencies [Hz], each")):
        values = getattr(s, key)
        if any(f > nyquist for f in values):
            raise ScenarioError(key, list(values), f"{what} at most {grid}")


def check_mismatch(s) -> None:
    """The perturbed plant (plant_mass_scale, plant_friction_scale) is valid."""
    for key, build in (("plant_mass_scale", s.plant_arm_parameters),
                       ("plant_friction_scale", s.plant_screw)):
        if not s.mismatched:
            break
        try:
            build()
        except InvalidParameterError as e:
            raise ScenarioError(key, getattr(s, key),
                                f"a scale giving a valid plant ({e.name}: {e.allowed})") from e


def check_applies(s) -> None:
    """Keys set away from their default where nothing would read them: refused, with why."""
    if s.adaptation != "plain" and s.controller not in ADAPTIVE_CONTROLLERS:
        raise ScenarioError("adaptation", s.adaptation,
                            f"'plain' for controller {s.controller!r} (adaptation chooses the "
                            "theta update of " + " or ".join(map(repr, ADAPTIVE_CONTROLLERS))
                            + ", which this controller does not have)")
    if s.friction_columns != "none":
        law = CONTROLLERS.get(s.controller)
        if law is None or not law.extends_regressor(s):
            raise ScenarioError("friction_columns", s.friction_columns,
                                "'none' unless the law has a regressor to extend: controller "
                                "'regressor_ilc' or 'adaptive_ilc_regressor', or 'adaptive_ilc' "
                                f"with psi = 'regressor' (here controller {s.controller!r}, psi "
                                f"{s.psi_form!r})")
    if s.plant_payload_mass == 0.0 and any(s.plant_payload_com):
        raise ScenarioError("plant_payload_com", list(s.plant_payload_com),
                            "[0.0, 0.0, 0.0] (the default) while plant_payload_mass = 0: it is "
                            "the payload's centre of mass, and there is no payload")
    if s.plant != "mujoco":
        for key in ("mujoco_timestep", "mujoco_integrator"):
            default = SCENARIO_KEYS[key].default
            if getattr(s, key) != default:
                shown = "none" if default is None else repr(default)
                raise ScenarioError(key, getattr(s, key),
                                    f"{shown} unless plant = 'mujoco' (a setting of MuJoCo's "
                                    f"integration; plant = {s.plant!r} steps with dt)")
    elif s.mujoco_timestep is not None:
        # the loop advances MuJoCo a whole number of its steps per control period
        period = s.dt if s.control_rate is None else 1.0 / s.control_rate
        m = period / s.mujoco_timestep
        k = round(m)
        if k < 1 or abs(m - k) > STEP_TOLERANCE * k:
            raise ScenarioError("mujoco_timestep", s.mujoco_timestep,
                                f"a step dividing the control period {period!r} s (1 / "
                                "control_rate, or dt without one) into a whole number of "
                                f"MuJoCo steps (here period / mujoco_timestep = {m!r}); "
                                "otherwise MuJoCo's clock drifts from the controller's")


def check_law_tables(s, origin) -> None:
    """A key written in a law table ``[controller.<law>]`` (``origin``: ``{key: table}``, as
    :func:`~pinilc.sim.scenario.toml.flatten` gives) of another law than ``s.controller`` set
    away from its default: refused, as every key that does not apply."""
    for name, table in origin.items():
        law = LAW_TABLES.get(table)
        spec = SCENARIO_KEYS[name]
        value = getattr(s, name)
        if law is None or law == s.controller or value == spec.default:
            continue
        shown = "none" if spec.default is None else repr(spec.default)
        raise ScenarioError(name, list(value) if isinstance(value, tuple) else value,
                            f"{shown} (its default) in [{table}] unless controller = {law!r} "
                            f"(a setting of the law {law!r}; controller {s.controller!r} does "
                            f"not read it{_own_law_keys(s.controller)})")


def _own_law_keys(controller: str) -> str:
    """"; its own keys are those of [table]: a, b" for a law with a law table, or "; it has no
    law table" (the keys a law table may set away from the default for ``controller``)."""
    tables = [t for t, law in LAW_TABLES.items() if law == controller]
    if not tables:
        return "; it has no law table"
    return "; its own keys are those of " + ", ".join(
        f"[{t}]: " + ", ".join(k for k, spec in SCENARIO_KEYS.items() if spec.table == t)
        for t in tables)


__all__ = ["ADAPTIVE_CONTROLLERS", "STEP_TOLERANCE", "check_applies", "check_law_tables",
           "check_extensions", "check_mismatch", "check_models", "check_rates", "check_steps",
           "control_period", "steps_per_period"]
