"""The kernel's records by owner (pinilc.sim.kernel.work): the plant's record holds no field of
the sampled controller's and no index-addressed array, the controller's none of the plant's
own (nor the plant's dynamics fields: the engines' nominal_dynamics reads none), both hold one
law record of the same type, the settings keep the nominal model's copies apart, and a
diagnostic is read by name."""

from __future__ import annotations

import inspect
import re
from pathlib import Path

import numpy as np

from pinilc.sim import setup as run_setup
from pinilc.sim.engines import codegen, native, pinocchio
from pinilc.sim.engines import kernel as driver
from pinilc.sim.kernel import servo, step, work
from pinilc.sim.scenario import Scenario

#: the plant's own fields: its integration and the step's diagnostics
PLANT_ONLY = ("qnew", "diag")
#: what the engines' dynamics read and write of the plant alone (``dynamics``, the plant's record)
PLANT_DYNAMICS = ("qx", "vx", "Mx", "bx")
#: what the engines' nominal_dynamics read (both records: the plant's and the controller's)
NOMINAL_DYNAMICS = ("qxn", "vxn", "vdxn", "adxn", "cb")


def _names(dtype, prefix=""):
    """Every field name of ``dtype``, nested ones as ``outer.inner``."""
    out = []
    for name in dtype.names:
        out.append(prefix + name)
        if dtype[name].names is not None:
            out += _names(dtype[name], prefix + name + ".")
    return out


def _fields(pattern, *sources):
    return {m for text in sources for m in re.findall(pattern, text)}


def _source(fn):
    return inspect.getsource(getattr(fn, "py_func", fn))


def test_the_plant_record_holds_no_controller_field_and_no_indexed_array():
    names = _names(work.work_dtype(3))
    assert not [f for f in names if f.split(".")[-1].startswith("sv_") or f == "cmdx"], names
    assert "out" not in [f.split(".")[-1] for f in names]
    assert not [c for c in dir(work) if c.startswith("OUT_")]
    assert set(work.diag_dtype().names) == {"force", "lam", "k_ctrl", "q_bad", "v_bad"}
    assert set(work.failure_dtype(3).names) == {"value", "gamma", "size", "beta", "s", "A"}


def test_the_controller_record_holds_none_of_the_plants_own_fields():
    X = work.controller_dtype(3)
    assert not set(PLANT_ONLY) & set(X.names), X.names
    assert not set(PLANT_DYNAMICS) & set(X.names), X.names
    assert set(PLANT_DYNAMICS) <= set(work.work_dtype(3).names)
    assert {f for f in X.names if f.startswith("sv_")} >= {"sv_u", "sv_qm", "sv_vm", "sv_dh"}


def test_both_records_hold_one_law_record_of_one_type():
    """The law and the solvers get ``W.law`` / ``X.law``: one numba type, compiled once."""
    for n in (3, 6, 12):
        law = work.law_dtype(n)
        assert work.work_dtype(n)["law"] == law == work.controller_dtype(n)["law"]
    assert {"q", "v", "e", "ed", "d", "tau0", "K", "s", "u", "w", "sigma", "ls", "sys", "red",
            "dec", "fail"} <= set(work.law_dtype(3).names)


def _nominal_sources():
    """The engines' nominal_dynamics (and what it calls): native, Pinocchio, compiled."""
    compiled = codegen._COMPILED_DYNAMICS
    compiled = compiled[:compiled.index("def dynamics(")]
    return (_source(native.nominal_dynamics), _source(native.nominal_terms),
            _source(pinocchio.nominal_dynamics), compiled)


def test_every_field_is_used_by_its_owner():
    """Each top-level field of the plant's record is named by the plant's code (the step, the
    driver, the engines' dynamics), each of the controller's by the controller's (the servo
    module, the driver, the engines' nominal_dynamics, the errors and nominal coordinates it
    shares with the step)."""
    dynamics = (Path(native.__file__).read_text() + Path(pinocchio.__file__).read_text()
                + codegen._COMPILED_DYNAMICS)
    used_dyn = _fields(r"\bW\.(\w+)", dynamics)
    assert set(PLANT_DYNAMICS) <= used_dyn
    plant = _fields(r"\bW\.(\w+)", Path(step.__file__).read_text(),
                    Path(driver.__file__).read_text(),
                    _source(run_setup.RunSetup.trial_args)) | used_dyn | _fields(
                        r"\bX\.(\w+)", *_nominal_sources())
    unused = set(work.work_dtype(3).names) - plant
    assert not unused, unused
    used_nominal = _fields(r"\bX\.(\w+)", *_nominal_sources())
    assert set(NOMINAL_DYNAMICS) <= used_nominal
    ctrl = (_fields(r"\bX\.(\w+)", Path(servo.__file__).read_text(),
                    Path(driver.__file__).read_text())
            | _fields(r"\bW\.(\w+)", _source(step.errors))
            | _fields(r"\bX\.(\w+)", _source(step.nominal_coordinates))
            | used_nominal)
    unused = set(work.controller_dtype(3).names) - ctrl
    assert not unused, unused


def test_the_nominal_dynamics_name_no_plant_field():
    """The engines' nominal_dynamics and the nominal coordinates the controller's measurement
    writes name none of the plant's dynamics fields, and ``control_sample`` calls
    nominal_dynamics on the controller's record, never dynamics."""
    named = _fields(r"\b[WX]\.(\w+)", *_nominal_sources(), _source(step.nominal_coordinates))
    assert not named & set(PLANT_DYNAMICS), named
    sample = _source(driver.control_sample)
    assert "nominal_dynamics(X, nom, npar, S.needs)" in sample
    assert not re.search(r"\bdynamics\(X", sample), sample


def test_the_settings_keep_the_nominal_models_copies_apart():
    S = work.settings_dtype(3)
    assert not [f for f in S.names if f in ("nscale", "nlam_up", "nlam_down")], S.names
    assert set(S["nominal"].names) == {"scale", "lam_up", "lam_down"} <= set(S.names)


def test_the_step_diagnostics_are_read_by_name():
    """After a trial the plant's W.diag holds the last step's nut force and Lambda (the
    record's last row) and the step of the command that acted."""
    sc = Scenario.paper().replace(duration=0.01, iterations=1, output_rate=1.0 / 5e-5)
    run = run_setup.prepare(sc)
    run.controller.begin_experiment(run.trial.n_steps, 1)
    rec, theta = run.trial.new_records()
    result = run.module.run_trial(*run.trial_args(0.0, rec, theta))
    assert result[0] == step.OK
    W, n = run.trial.work, run.trial.n
    base = 1 + 9 * n
    k_out = int(result[2])
    assert W.diag.force == rec[k_out - 1, base + 1] and np.isfinite(W.diag.force)
    assert W.diag.lam == rec[k_out - 1, base + 2] in (run.plant.lambda_up,
                                                      run.plant.lambda_down)
    assert W.diag.k_ctrl == run.trial.n_steps - 1
    assert W.law.fail.size == 0
