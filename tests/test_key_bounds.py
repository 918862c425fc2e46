"""Every numeric scenario key at its bounds: the bound itself (or the last
number inside an open bound) is accepted or refused with a ScenarioError, never another
exception; the first number outside is refused naming the key; integer keys refuse values the
kernels cannot hold, in a scenario and in a sweep grid. A few keys at their bounds run a tiny
simulation on the compiled engine."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pinilc.errors import InvalidParameterError, ScenarioError
from pinilc.experiments.sweep import parse_grid_arg, plan_sweep
from pinilc.sim.scenario import SCENARIO_KEYS, Scenario
from pinilc.sim.scenario.rules import MAX_STEPS

NUMERIC = ("int", "float", "optional_float", "optional_int", "joints", "list", "vector")
INTEGER = ("int", "optional_int")
BASE = dict(duration=0.05, dt=1e-3, output_rate=100.0, iterations=1)
#: the keys that only mean something with others set (their rules refuse them otherwise)
CONTEXT = {
    "control_delay": dict(control_rate=1000.0),  # 50 samples a trial: more than the bound 8
    "encoder_counts": dict(control_rate=100.0),
    "observer_order": dict(control_rate=100.0, servo_law="implicit",
                           disturbance_observer=0.5),
    "disturbance_observer": dict(control_rate=100.0, servo_law="implicit"),
    "leakage": dict(adaptation="leakage"),
    "deadzone": dict(adaptation="deadzone"),
    "theta_bound": dict(adaptation="projection"),
    "sign_epsilon": dict(sign="tanh"),
    "servo_bandwidth": dict(control_rate=100.0),
    "servo_damping": dict(control_rate=100.0),
}
KEYS = [k for k, s in SCENARIO_KEYS.items() if s.kind in NUMERIC]


def _value(spec, x):
    if spec.kind == "list":
        return [x] * max(1, len(spec.default))
    if spec.kind == "vector":
        return [x] * len(spec.default)
    return x


def _inside(spec):
    """The extreme numbers the key's own bounds allow."""
    out = []
    step = (lambda b, d: b + d) if spec.kind in INTEGER else math.nextafter
    if spec.low is not None:
        out.append(step(spec.low, 1 if spec.kind in INTEGER else math.inf)
                   if spec.low_open else spec.low)
    if spec.high is not None:
        out.append(step(spec.high, -1 if spec.kind in INTEGER else -math.inf)
                   if spec.high_open else spec.high)
    elif spec.kind not in INTEGER:
        out.append(1e300)
    return out


def _outside(spec):
    out = []
    if spec.kind in INTEGER:
        if spec.low is not None:
            out.append(spec.low if spec.low_open else spec.low - 1)
        out.append(2 ** 64 if spec.high is None else (spec.high if spec.high_open
                                                      else spec.high + 1))
        out.append(1.5)  # not an integer
    else:
        if spec.low is not None:
            out.append(spec.low if spec.low_open else math.nextafter(spec.low, -math.inf))
        if spec.high is not None:
            out.append(spec.high if spec.high_open else math.nextafter(spec.high, math.inf))
        out += [math.inf, math.nan]
    return out


def _build(key, x):
    spec = SCENARIO_KEYS[key]
    return Scenario.paper().replace(**{**BASE, **CONTEXT.get(key, {}), key: _value(spec, x)})


@pytest.mark.parametrize("key", KEYS)
def test_every_numeric_key_at_its_bounds(key):
    spec = SCENARIO_KEYS[key]
    for x in _inside(spec):
        try:
            _build(key, x)
        except ScenarioError:
            pass  # a rule between keys may refuse an extreme: with a message, not a traceback
    for x in _outside(spec):
        with pytest.raises(ScenarioError, match=rf"`{key}` = "):
            _build(key, x)


@pytest.mark.parametrize("key", [k for k in KEYS if SCENARIO_KEYS[k].kind in INTEGER
                                 and k != "screw_joint"])
def test_integer_keys_accept_their_bounds(key):
    """The declared bounds of an integer key are values the scenario takes (screw_joint's is
    the most joints a robot may have; the paper's arm takes 0 only)."""
    for x in _inside(SCENARIO_KEYS[key]):
        assert getattr(_build(key, x), key) == x


@pytest.mark.parametrize("key", [k for k in KEYS if SCENARIO_KEYS[k].kind in INTEGER
                                 and k != "seed"])
def test_integer_keys_are_bounded_in_sweep_grids(key):
    spec = SCENARIO_KEYS[key]
    assert spec.high is not None, f"{key} has no upper bound"
    with pytest.raises(ScenarioError, match=rf"grid '{key}=.*`{key}` = {spec.high + 1} is "
                                            r"invalid"):
        parse_grid_arg(f"{key}={spec.low},{spec.high + 1}")


def test_sweep_seeds_are_bounded():
    """Seeds are not a grid key; the seed list is checked like the key."""
    base = Scenario.paper().replace(**BASE)
    with pytest.raises(InvalidParameterError, match=r"`seeds` = .* <= 9223372036854775807"):
        plan_sweep(base, {}, [0, 2 ** 64])
    with pytest.raises(ScenarioError, match=r"seed"):
        parse_grid_arg(f"seed=0,{2 ** 63}")


def test_step_counts_beyond_2_to_the_53_are_refused_in_scenarios_and_grids():
    for changes in (dict(duration=1e300), dict(duration=1e6, dt=1e-12)):
        with pytest.raises(ScenarioError, match=r"`dt` = .* at most 2\^53"):
            Scenario.paper().replace(**changes)
    with pytest.raises(ScenarioError, match=r"at most 2\^53"):
        plan_sweep(Scenario.paper().replace(**BASE), {"duration": [0.05, 1e300]}, 1)
    assert MAX_STEPS == 2 ** 53
    with pytest.raises(ScenarioError, match=r"`output_rate` = 5e-324"):
        Scenario.paper().replace(output_rate=5e-324)  # 1/(rate dt) overflows


SIM = dict(duration=0.05, dt=5e-5, output_rate=100.0, iterations=2, engine="compiled",
           control_rate=10000.0, servo_law="implicit")


def test_keys_at_their_bounds_simulate_on_the_compiled_engine():
    """encoder_counts = 2^31 quantises by 2 pi / 2^31 rad: the errors stay of the order of
    the unquantised run's (1e-4 rad; the velocity's backward difference sees 2.9e-5 rad/s
    steps, which changes joint 3's small error by about 60 %), not hundreds of rad (what
    an overflow of the quantisation gives); control_delay = 8 and seed = 2^63 - 1 run with
    finite metrics."""
    from pinilc.sim.simulate import run_experiment

    plain = run_experiment(Scenario.paper().replace(**SIM))
    assert plain.ok, plain.message
    fine = run_experiment(Scenario.paper().replace(**SIM, encoder_counts=2 ** 31))
    assert fine.ok and fine.engine == "compiled", fine.message
    np.testing.assert_allclose(fine.final_max_abs_e, plain.final_max_abs_e, rtol=0,
                               atol=1e-4, err_msg="max|e| with 2^31 counts vs unquantised")
    for changes in (dict(control_delay=8), dict(seed=2 ** 63 - 1)):
        exp = run_experiment(Scenario.paper().replace(**SIM, **changes))
        assert exp.engine == "compiled" and len(exp.trials) >= 1, changes
        assert np.all(np.isfinite(exp.trials[0].max_abs_e)), changes
