"""The two engines against each other, the generated dynamics against Pinocchio, the solvers,
the engine policy and the engine cache.

Both engines run the same compiled driver and step (pinilc.sim.kernel.step) and the same laws; they
differ only in where M(q) and the bias come from (the code generated from the SymPy model, or
Pinocchio's CRBA / nonLinearEffects and the nominal model's terms). Short trials (0.05-0.3 s,
2 iterations) keep the file fast.

Tolerances (measured on this machine for the whole matrix below, 2 x 0.3 s at dt = 5e-5:
<= 7.4e-12 relative for every controller, coordinate, scheme and sign law)
----------
* ``RTOL_SGN = 1e-10``: exact sgn. The implicit sign step solves a strictly convex problem
  whose minimiser is a Lipschitz function of its data, so round-off cannot flip it into another
  branch; a flip of the selected pattern changes the command by s or gamma |w|_1, i.e. the
  arrays at 1e-6 or more.
* ``RTOL_TANH = 1e-6``: the smooth boundary layer.
* The explicit scheme with the tanh layer chatters with an amplitude proportional to h and is
  chaotic: round-off differences reach O(1) after ~0.2 s (sigma flips between +-1 in both the
  old and the new Pinocchio engine) with the default eps = 1e-3. It is compared with a wider
  layer (eps = 0.05) on 0.05 s trials, where the step is smooth.
"""

from __future__ import annotations

import importlib
import os
import pkgutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import pinilc
from pinilc.control import CONTROLLERS
from pinilc.errors import InvalidParameterError
from pinilc.model.arm import Arm
from pinilc.model.plant import COORDINATES
from pinilc.model.regressor import arm_base_parameters
from pinilc.sim.engines import ENGINES, cache, codegen, compiled_refusal, select_engine, sources
from pinilc.sim.kernel.inclusion import solve_linear
from pinilc.sim.kernel.solvers import decoupled_solve, linear_solve, sign_inclusion, tanh_equation
from pinilc.sim.kernel.step import SCHEMES, SIGNS
from pinilc.sim.results.experiment import ARRAY_FIELDS, METRIC_NAMES
from pinilc.sim.scenario import Scenario
from pinilc.sim.simulate import run_experiment

RTOL_SGN = 1e-10
RTOL_TANH = 1e-6
RTOL_DYNAMICS = 1e-12   # generated M, bias, C w, G, Y_b vs Pinocchio


def short(**kw) -> Scenario:
    base = dict(duration=0.3, iterations=2, output_rate=2000.0)
    base.update(kw)
    return Scenario.paper().replace(**base)


def assert_agree(ref, comp, rtol, what):
    """Same status, message, steps, draws; metrics and stored arrays within rtol (relative to
    each column's largest magnitude)."""
    assert ref.engine == "pinocchio" and comp.engine == "compiled", (ref.engine, comp.engine)
    assert comp.status == ref.status, f"{what}: status {comp.status} vs {ref.status}"
    assert comp.message == ref.message, f"{what}: message\n{comp.message}\n{ref.message}"
    assert comp.iterations == ref.iterations, f"{what}: iterations"
    for tr, tc in zip(ref.trials, comp.trials, strict=True):
        it = tr.iteration
        assert tc.steps == tr.steps and tc.status == tr.status, f"{what}: trial {it}"
        assert tc.disturbance_amplitude == tr.disturbance_amplitude, f"{what}: d_m {it}"
        for name in METRIC_NAMES:
            np.testing.assert_allclose(getattr(tc, name), getattr(tr, name), rtol=rtol,
                                       atol=1e-300, err_msg=f"{what}: {name} of iteration {it}")
        for name in ARRAY_FIELDS:
            a, b = getattr(tr, name), getattr(tc, name)
            if a is None:
                assert b is None, f"{what}: {name} should be None"
                continue
            assert a.shape == b.shape, f"{what}: shape of {name}, iteration {it}"
            scale = np.max(np.abs(np.nan_to_num(a)), axis=0) if a.size else 1.0
            scale = np.where(scale > 0, scale, 1.0)
            np.testing.assert_allclose(b / scale, a / scale, rtol=0, atol=rtol, equal_nan=True,
                                       err_msg=f"{what}: {name} of iteration {it}")


def both(scenario):
    return (run_experiment(scenario.replace(engine="pinocchio")),
            run_experiment(scenario.replace(engine="compiled")))


# ------------------------------------------------------------------ the agreement matrix
MATRIX = [(c, coord, scheme, sign) for c in CONTROLLERS for coord in COORDINATES
          for scheme in SCHEMES for sign in SIGNS
          if sign == "exact" or CONTROLLERS[c].switching]


@pytest.mark.parametrize(("controller", "coordinate", "scheme", "sign"), MATRIX,
                         ids=["-".join(m) for m in MATRIX])
def test_engines_agree(controller, coordinate, scheme, sign):
    extra = {}
    if scheme == "explicit" and sign == "tanh":
        extra = dict(duration=0.05, sign_epsilon=0.05)  # out of the chaotic chattering regime
    sc = short(controller=controller, coordinate=coordinate, scheme=scheme, sign=sign, **extra)
    ref, comp = both(sc)
    assert_agree(ref, comp, RTOL_TANH if sign == "tanh" else RTOL_SGN,
                 f"{controller}/{coordinate}/{scheme}/{sign}")


SETTINGS = {
    "projection": dict(adaptation="projection", theta_bound=(0.5,) * 5),
    "leakage": dict(adaptation="leakage", leakage=0.1),
    "deadzone": dict(adaptation="deadzone", deadzone=(0.05, 0.05, 0.05)),
    "rotor_inertia": dict(rotor_inertia=1e-4, coordinate="nut_position"),
    "torque_limit": dict(torque_limit=(0.3, 5.0, 5.0), coordinate="nut_position"),
    "control_rate": dict(control_rate=1e4, coordinate="direct"),
    "control_rate_pd": dict(controller="pd", control_rate=1e4, coordinate="direct"),
    "servo_implicit": dict(control_rate=1e4, servo_law="implicit", coordinate="nut_position",
                           control_delay=1, disturbance_observer=1.0, observer_order=1),
    "servo_zoh_encoder": dict(control_rate=1e4, control_delay=1, encoder_counts=4096),
    "mismatch": dict(plant_mass_scale=(1.2, 1.2, 1.2), plant_friction_scale=1.2),
    "mismatch_ct": dict(controller="computed_torque", plant_mass_scale=(1.2, 1.2, 1.2)),
    "mismatch_pd_plus": dict(controller="pd_plus", plant_length_scale=(1.1, 1.1)),
    "mismatch_regressor": dict(controller="regressor_ilc", plant_mass_scale=(0.8, 1.1, 1.3)),
    "signed_lambda": dict(lambda_convention="signed", coordinate="nut_position"),
    "quoted_lambdas": dict(lambda_up=0.3064, lambda_down=0.1428),
}


@pytest.mark.parametrize("name", list(SETTINGS))
def test_engines_agree_on_every_setting(name):
    ref, comp = both(short(**SETTINGS[name]))
    assert_agree(ref, comp, RTOL_SGN, name)


def test_divergence_is_a_status_with_the_same_message():
    ref, comp = both(short(scheme="explicit", coordinate="screw_angle"))
    assert ref.status == "diverged" and "left the bounds" in ref.message
    assert_agree(ref, comp, RTOL_SGN, "explicit screw_angle divergence")


# ------------------------------------------------------------------ generated dynamics
def random_states(n, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (np.concatenate([rng.uniform(-1.0, 1.0, 1), rng.uniform(-np.pi, np.pi, 2)]),
               rng.normal(0.0, 3.0, 3), rng.normal(0.0, 20.0, 3))


@pytest.fixture(scope="module")
def compiled():
    return codegen.load_engine("compiled")


def test_generated_dynamics_match_pinocchio(compiled):
    """M, C q' + G, C w, G and the base regressor of the generated code against CRBA, RNEA,
    computeCoriolisMatrix, computeGeneralizedGravity and computeJointTorqueRegressor."""
    arm = Arm.paper()
    p = arm.parameters
    par = (p.m1, p.m2, p.m3, p.l1, p.l2, p.g)
    model, data = arm.model, arm.model.createData()
    cols = list(arm_base_parameters(arm).independent)
    for q, v, a in random_states(50, seed=3):
        Mp = pin.crba(model, data, q)
        np.testing.assert_allclose(np.array(compiled.mass_matrix(*q, *par)),
                                   np.triu(Mp) + np.triu(Mp, 1).T, rtol=RTOL_DYNAMICS,
                                   atol=1e-14, err_msg=f"M vs CRBA at q={q}")
        np.testing.assert_allclose(np.array(compiled.bias(*q, *v, *par)),
                                   pin.rnea(model, data, q, v, np.zeros(3)), rtol=RTOL_DYNAMICS,
                                   atol=1e-12, err_msg=f"C v + G vs RNEA at q={q}")
        C = pin.computeCoriolisMatrix(model, data, q, v)
        np.testing.assert_allclose(np.array(compiled.coriolis(*q, *v, *a, *par)), C @ a,
                                   rtol=RTOL_DYNAMICS, atol=1e-12, err_msg="C(q, v) w")
        np.testing.assert_allclose(np.array(compiled.gravity(*q, *par)),
                                   pin.computeGeneralizedGravity(model, data, q),
                                   rtol=RTOL_DYNAMICS, atol=1e-12, err_msg="G(q)")
        Y = pin.computeJointTorqueRegressor(model, data, q, v, a)[:, cols]
        np.testing.assert_allclose(np.array(compiled.regressor(*q, *v, *a, *par)), Y,
                                   rtol=RTOL_DYNAMICS, atol=1e-12,
                                   err_msg=f"generated Y_b vs Pinocchio's regressor at q={q}")


def test_engine_modules_are_the_driver_with_one_line_of_their_own():
    """Each engine module is the driver's whole text under a do-not-edit
    header; the engines differ in the one line that imports ``dynamics``."""
    assert codegen.cached_dynamics_source() == codegen.dynamics_source()
    assert "math.cos(q3)" in codegen.dynamics_source()
    driver = codegen.KERNEL_TEMPLATE.read_text().split("\n")
    texts = {e: codegen.engine_source(e) for e in ("compiled", "pinocchio")}
    for engine, text in texts.items():
        assert text.startswith("# Generated by pinilc.sim.engines.codegen")
        assert "Do not edit" in text
        body = text.split("\n")[3:]
        assert len(body) == len(driver)
        differ = [i for i, (a, b) in enumerate(zip(body, driver, strict=True)) if a != b]
        assert len(differ) == (1 if engine == "compiled" else 0), engine
        path = codegen.engine_path(engine, text)
        assert path.name.startswith(f"pinilc_{engine}_") and path.parent == cache.cache_dir()
    line = [x for x in texts["compiled"].split("\n") if x.endswith(codegen.ENGINE_MARK)]
    assert line == [f"from {codegen.dynamics_module_name()} import "
                    f"{', '.join(codegen.GENERATED)}  {codegen.ENGINE_MARK}"]
    assert ("from pinilc.sim.engines.pinocchio import ENGINE, dynamics, nominal_dynamics"
            in texts["pinocchio"])


#: a compiled source, the same with other docstrings / comments / blank lines, and with a
#: changed constant
LAW = '''"""A law."""

def gain(x):
    """Half of x."""
    return 0.5 * x  # eq. (7)
'''
LAW_REDOCUMENTED = '''"""A law, documented at length."""


def gain(x):
    """Half of x [N], see eq. (7)."""
    # the factor of eq. (7)
    return 0.5 * x
'''
LAW_CHANGED = LAW.replace("0.5 * x", "0.25 * x")


def test_cache_key_ignores_docstrings_and_comments_but_not_code():
    text = codegen.engine_source("pinocchio")
    key = codegen.engine_key(text, {"pinilc.control.law": LAW})
    assert codegen.engine_key(text, {"pinilc.control.law": LAW_REDOCUMENTED}) == key, \
        "a docstring / comment edit of a compiled source changed the key"
    assert codegen.engine_key(text, {"pinilc.control.law": LAW_CHANGED}) != key, \
        "a changed constant of a compiled source kept the key"
    redoc = text.replace('"""One trial of', '"""One documented trial of')
    assert redoc != text
    assert codegen.engine_key(redoc + "\n# a comment\n", {"pinilc.control.law": LAW}) == key
    recoded = text.replace("countdown = 1\n", "countdown = 2\n")
    assert recoded != text
    assert codegen.engine_key(recoded, {"pinilc.control.law": LAW}) != key


def test_an_engine_module_differing_only_in_docstrings_is_kept(tmp_path, monkeypatch):
    """Rewriting it would change the file numba stamps its machine code with: a rebuild."""
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path))
    path = codegen.write_engine("pinocchio")
    assert path.parent == tmp_path
    kept = path.read_text().replace('"""One trial of', '"""An older docstring: one trial of')
    path.write_text(kept + "# an older comment\n")
    assert codegen.write_engine("pinocchio") == path
    assert path.read_text() == kept + "# an older comment\n", "the module was rewritten"
    path.write_text(kept.replace("countdown = 1\n", "countdown = 2\n"))
    codegen.write_engine("pinocchio")
    assert path.read_text() == codegen.engine_source("pinocchio"), "changed code was kept"


def test_every_module_with_numba_functions_is_in_the_cache_key():
    """numba's cache checks only the file of the cached function: every module whose numba
    functions the driver compiles must be part of the key, or stale code could be reused."""
    jitted = []
    for mod in pkgutil.walk_packages(pinilc.__path__, "pinilc."):
        spec = importlib.util.find_spec(mod.name)
        if spec is None or not spec.origin or not spec.origin.endswith(".py"):
            continue
        # its imports, read from its syntax tree (the generated module's header inside a
        # string of codegen.py is not an import)
        if "pinilc.jit" in sources._pinilc_imports(mod.name) or mod.name == "pinilc.jit":
            jitted.append(mod.name)
    # the driver (which uses numba's njit itself): its text is the engine module's text
    jitted = [m for m in jitted if m != "pinilc.sim.engines.kernel"]
    missing = sorted(set(jitted) - set(sources.KERNEL_SOURCES))
    assert not missing, f"numba modules missing from sources.KERNEL_SOURCES: {missing}"


#: a new process's script up to one short paper experiment on the compiled engine
NEW_PROCESS_RUN = (
    "from pinilc.sim.engines import codegen\n"
    "from pinilc.sim.scenario import Scenario\n"
    "from pinilc.sim.simulate import run_experiment\n"
    "s = Scenario.paper().replace(duration=0.01, iterations=1, engine='compiled')\n"
    "run_experiment(s)\n"
)


def in_a_new_process(script):
    """The standard output of ``script`` run by a new Python process."""
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env=dict(os.environ), timeout=900, check=True).stdout


def test_cache_works_across_processes():
    """A second process loads the driver from numba's on-disk cache (no compilation)."""
    run_experiment(short(duration=0.01, iterations=1, engine="compiled"))
    script = (
        NEW_PROCESS_RUN +
        "from pinilc.sim.setup import prepare\n"
        "st = prepare(s).module.run_trial.stats  # the module the run used\n"
        "print(sum(st.cache_hits.values()), sum(st.cache_misses.values()))\n")
    hits, misses = (int(x) for x in in_a_new_process(script).split()[-2:])
    assert hits >= 1 and misses == 0, f"second process: {hits} cache hits, {misses} misses"


def test_a_continuous_run_calls_only_its_entry_point_and_a_sampled_run_the_other():
    """The sampled regime is an entry point of its own (compile only what a
    run uses): in a fresh process a continuous run leaves ``run_sampled`` and the servo's
    ``control_sample`` without a compiled or loaded signature, and a sampled run then uses
    ``run_sampled``."""
    script = (
        NEW_PROCESS_RUN +
        "from pinilc.sim.setup import prepare\n"
        "m = prepare(s).module  # the module of the run\n"
        "print(len(m.run_trial.overloads), len(m.run_sampled.overloads),\n"
        "      len(m.control_sample.overloads))\n"
        "run_experiment(s.replace(control_rate=2000.0))\n"
        "print(len(m.run_trial.overloads), len(m.run_sampled.overloads))\n")
    out = in_a_new_process(script)
    first, second = out.strip().splitlines()[-2:]
    assert first.split() == ["1", "0", "0"], out
    assert second.split() == ["1", "1"], out


# ------------------------------------------------------------------ the engine policy
def test_auto_picks_the_compiled_engine_for_every_scenario_key():
    assert ENGINES == ("auto", "pinocchio", "compiled", "native")
    assert Scenario.paper().engine == "auto"
    for name, kw in SETTINGS.items():
        assert select_engine(short(**kw)) == "compiled", name
    for c in CONTROLLERS:
        assert select_engine(short(controller=c)) == "compiled", c
    assert select_engine(short(engine="pinocchio")) == "pinocchio"
    exp = run_experiment(short(duration=0.01, iterations=1))
    assert exp.engine == "compiled"


def test_a_urdf_arm_runs_on_pinocchio_and_compiled_refuses_it_by_name():
    arm = Arm.from_urdf(Path(__file__).resolve().parents[1] / "urdf" / "pinilc_arm.urdf")
    sc = short(duration=0.01, iterations=1)
    from pinilc.model.plant import Plant

    plant = Plant(arm, sc.screw(), sc.coordinate)
    assert "URDF" in compiled_refusal(sc, plant)
    assert select_engine(sc, plant=plant) == "pinocchio"
    with pytest.raises(InvalidParameterError, match="URDF"):
        select_engine(sc.replace(engine="compiled"), plant=plant)
    assert run_experiment(sc, plant=plant).engine == "pinocchio"


def test_unknown_engine_is_rejected():
    with pytest.raises(InvalidParameterError, match="engine"):
        Scenario.paper().replace(engine="fortran")


# ------------------------------------------------------------------ the solvers
def random_system(rng, n):
    B = rng.normal(size=(n, n))
    A = B @ B.T + n * np.eye(n) * rng.uniform(0.01, 1.0)
    return (A, rng.normal(0.0, 3.0, n), rng.uniform(0.0, 2.0, n) * (rng.uniform() < 0.8),
            float(rng.uniform(0.0, 1.0) * (rng.uniform() < 0.7)))


@pytest.mark.parametrize("n", [1, 2, 3, 4, 7])
def test_linear_solve_closed_form_and_elimination(n):
    rng = np.random.default_rng(5 + n)
    for _ in range(50):
        A, b, _, _ = random_system(rng, n)
        x = np.zeros(n)
        assert solve_linear(A, b, n, x, np.zeros((n, n + 1)))
        np.testing.assert_allclose(A @ x, b, rtol=1e-11, atol=1e-11, err_msg=f"n={n}")
        np.testing.assert_array_equal(linear_solve(A, b), x)
    assert not solve_linear(np.zeros((n, n)), np.ones(n), n, np.zeros(n), np.zeros((n, n + 1)))
    with pytest.raises(ZeroDivisionError, match="singular"):
        linear_solve(np.zeros((n, n)), np.ones(n))


def test_decoupled_solve_equals_the_full_solve():
    rng = np.random.default_rng(8)
    for n in (3, 5):
        for _ in range(30):
            A, b, _, _ = random_system(rng, n)
            A[0, 1:] = A[1:, 0] = 0.0  # joint 0 decoupled, like the lift
            x = decoupled_solve(A, b)
            np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-11, atol=1e-12)
            assert x[0] == b[0] / A[0, 0]  # one division for the decoupled joint


@pytest.mark.parametrize("n", [2, 3, 5])
def test_sign_inclusion_is_the_convex_minimiser(n):
    rng = np.random.default_rng(21 + n)
    for _ in range(60):
        A, beta, s, g = random_system(rng, n)
        w, sigma, pattern = sign_inclusion(A, beta, s, g)
        res = A @ w - beta + s * sigma + g * sigma * np.sum(np.abs(w))
        np.testing.assert_allclose(res, 0.0, atol=1e-9, err_msg="inclusion residual")
        assert np.all(np.abs(sigma) <= 1 + 1e-12)
        assert np.all(sigma[w > 0] == 1) and np.all(sigma[w < 0] == -1)

        def f(x, A=A, beta=beta, s=s, g=g):
            return 0.5 * x @ A @ x - beta @ x + s @ np.abs(x) + 0.5 * g * np.sum(np.abs(x))**2

        f0 = f(w)
        for d in rng.normal(size=(50, n)) * 1e-4:
            assert f(w + d) >= f0 - 1e-12
        # the hint of the found pattern is accepted as is
        w2, sigma2, p2 = sign_inclusion(A, beta, s, g, hint=pattern)
        np.testing.assert_array_equal(w2, w)


def test_tanh_equation_solves_and_approaches_the_sign_solution():
    rng = np.random.default_rng(4)
    for _ in range(40):
        A, beta, s, g = random_system(rng, 3)
        w, sigma = tanh_equation(A, beta, s, g, 1e-3)
        sw = sigma @ w
        res = A @ w - beta + s * sigma + g * sigma * sw
        np.testing.assert_allclose(res, 0.0, atol=1e-9)
        np.testing.assert_allclose(sigma, np.tanh(w / 1e-3), atol=1e-15)
        ws, _, _ = sign_inclusion(A, beta, s, g)
        np.testing.assert_allclose(w, ws, atol=5e-2 * (1 + np.abs(ws).max()))


def test_singular_inclusion_raises_zero_division_not_nan():
    with pytest.raises(ZeroDivisionError, match="singular"):
        sign_inclusion(np.zeros((1, 1)), np.array([1.0]), np.array([0.5]), 0.0)
    with pytest.raises(ZeroDivisionError, match="singular"):
        sign_inclusion(np.zeros((2, 2)), np.array([1.0, 1.0]), np.zeros(2), 0.0)
