"""Tests of pinilc.output.export: CSV, MATLAB and pandas round trips of an Experiment.

The trials are SYNTHETIC (random arrays made up here, not simulation output): the tests check
that every number and unit reaches the file and comes back, not any physics.
"""

from __future__ import annotations

import csv
import os

import numpy as np
import pytest
import scipy.io

from pinilc.errors import InvalidParameterError, OptionalDependencyError, ResultFormatError
from pinilc.output import export
from pinilc.sim.results.experiment import Experiment, Trial
from pinilc.sim.scenario import Scenario

JOINT_FIELDS = ("q", "v", "qd", "vd", "e", "edot", "tau")


def _trial(iteration: int, rng, k: int, *, adaptive: bool, law: bool) -> Trial:
    def a3():
        return rng.standard_normal((k, 3))

    e, edot = a3(), a3()
    return Trial(
        iteration=iteration, t=np.linspace(0.0, 4.0, k) + rng.uniform(0, 1e-3), q=a3(), v=a3(),
        qd=a3(), vd=a3(), e=e, edot=edot, tau=a3(), motor_torque=rng.standard_normal(k),
        nut_force=rng.standard_normal(k), lam=np.where(rng.random(k) < 0.5, 0.2489, 0.1046),
        theta=rng.standard_normal((k, 5)) if adaptive else None,
        disturbance_amplitude=float(rng.uniform(-1, 1)),
        max_abs_e=np.abs(e).max(axis=0), max_abs_edot=np.abs(edot).max(axis=0),
        rms_e=np.sqrt((e ** 2).mean(axis=0)), rms_edot=np.sqrt((edot ** 2).mean(axis=0)),
        status="ok", message="", steps=k - 1,
        edot_law=a3() if law else None, sigma=np.sign(a3()) if law else None)


def experiment(n=3, k=17, seed=0, adaptive=True, law=True, **scenario) -> Experiment:
    rng = np.random.default_rng(seed)
    trials = [_trial(i, rng, k + i, adaptive=adaptive, law=law) for i in range(1, n + 1)]
    sc = Scenario.paper().replace(**scenario) if scenario else Scenario.paper()
    return Experiment(scenario=sc, trials=trials, seed=seed, engine="synthetic")


def _read_csv(path):
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


def _expected_headers(coordinate: str, *, adaptive=True, law=True, iteration=True):
    pos, vel = ("rad", "rad/s") if coordinate == "screw_angle" else ("m", "m/s")
    cmd = "N" if coordinate == "direct" else "N m"
    units = {"q": pos, "v": vel, "qd": pos, "vd": vel, "e": pos, "edot": vel, "tau": cmd}
    rates = {"q": "rad", "v": "rad/s", "qd": "rad", "vd": "rad/s", "e": "rad", "edot": "rad/s",
             "tau": "N m"}
    out = (["iteration"] if iteration else []) + ["t [s]"]
    for f in JOINT_FIELDS:
        out += [f"{f}1 [{units[f]}]", f"{f}2 [{rates[f]}]", f"{f}3 [{rates[f]}]"]
    out += ["motor_torque [N m]", "nut_force [N]", "lambda [-]"]
    if law:
        out += [f"edot_law1 [{vel}]", "edot_law2 [rad/s]", "edot_law3 [rad/s]"]
        out += ["sigma1 [-]", "sigma2 [-]", "sigma3 [-]"]
    if adaptive:
        out += [f"theta_{c} [eq. (7)]" for c in range(1, 6)]
    return out


def _expected_rows(tr, *, adaptive=True, law=True):
    cols = [tr.t]
    for f in JOINT_FIELDS:
        cols += [getattr(tr, f)[:, j] for j in range(3)]
    cols += [tr.motor_torque, tr.nut_force, tr.lam]
    if law:
        cols += [tr.edot_law[:, j] for j in range(3)] + [tr.sigma[:, j] for j in range(3)]
    if adaptive:
        cols += [tr.theta[:, c] for c in range(5)]
    return np.column_stack(cols)


@pytest.mark.parametrize("coordinate", ["screw_angle", "nut_position", "direct"])
def test_long_csv_round_trips_every_number(tmp_path, coordinate):
    exp = experiment(coordinate=coordinate)
    (path,) = export.to_csv(exp, tmp_path / "out")
    assert path == tmp_path / "out" / export.CSV_NAME
    head, rows = _read_csv(path)
    assert head == _expected_headers(coordinate), head
    assert len(rows) == sum(tr.t.size for tr in exp.trials)
    its = np.array([int(r[0]) for r in rows])
    values = np.array([[float(x) for x in r[1:]] for r in rows])
    for tr in exp.trials:
        np.testing.assert_array_equal(values[its == tr.iteration], _expected_rows(tr),
                                      err_msg=f"CSV values of iteration {tr.iteration}")
    assert sorted(os.listdir(tmp_path / "out")) == [export.CSV_NAME], "temporary file left"


def test_per_iteration_csv(tmp_path):
    exp = experiment(n=2, adaptive=False, law=False)
    paths = export.to_csv(exp, tmp_path, per_iteration=True)
    assert [p.name for p in paths] == ["timeseries_it1.csv", "timeseries_it2.csv"]
    for p, tr in zip(paths, exp.trials, strict=True):
        head, rows = _read_csv(p)
        assert head == _expected_headers("screw_angle", adaptive=False, law=False,
                                         iteration=False)
        np.testing.assert_array_equal(np.array(rows, dtype=float),
                                      _expected_rows(tr, adaptive=False, law=False),
                                      err_msg=f"{p.name}")


def test_time_series_table():
    exp = experiment(n=2)
    table = export.time_series(exp)
    assert list(table) == _expected_headers("screw_angle")
    n = sum(tr.t.size for tr in exp.trials)
    assert all(v.shape == (n,) for v in table.values())
    assert table["iteration"].dtype.kind == "i"


def test_missing_optional_arrays_are_nan(tmp_path):
    exp = experiment(n=2)
    exp.trials[0].theta = None
    exp.trials[0].edot_law = None
    table = export.time_series(exp)
    first = table["iteration"] == 1
    assert np.isnan(table["theta_1 [eq. (7)]"][first]).all()
    assert np.isnan(table["edot_law2 [rad/s]"][first]).all()
    np.testing.assert_array_equal(table["theta_1 [eq. (7)]"][~first], exp.trials[1].theta[:, 0])


def test_mat_round_trip(tmp_path):
    exp = experiment(n=3, coordinate="nut_position")
    path = export.to_mat(exp, tmp_path / "run.mat")
    assert sorted(os.listdir(tmp_path)) == ["run.mat"], "temporary file left"
    s = scipy.io.loadmat(path, simplify_cells=True)
    assert s["schema"] == export.MAT_SCHEMA
    assert s["coordinate"] == "nut_position" and s["status"] == "ok"
    assert s["engine"] == "synthetic" and s["seed"] == 0
    assert Scenario.from_toml_string(s["scenario"]) == exp.scenario
    assert list(s["units"]["q"]) == ["m", "rad", "rad"]
    assert list(s["units"]["tau"]) == ["N m", "N m", "N m"]
    assert s["units"]["lambda"] == "-" and s["units"]["t"] == "s"
    assert len(s["trials"]) == 3
    for got, tr in zip(s["trials"], exp.trials, strict=True):
        assert got["iteration"] == tr.iteration and got["status"] == "ok"
        assert got["disturbance_amplitude"] == tr.disturbance_amplitude
        np.testing.assert_array_equal(got["t"], tr.t, err_msg="t")
        for f in JOINT_FIELDS + ("edot_law", "sigma", "theta"):
            np.testing.assert_array_equal(got[f], getattr(tr, f), err_msg=f)
        for f, stem in (("motor_torque", "motor_torque"), ("nut_force", "nut_force"),
                        ("lam", "lambda")):
            np.testing.assert_array_equal(got[stem], getattr(tr, f), err_msg=stem)
        for m in ("max_abs_e", "max_abs_edot", "rms_e", "rms_edot"):
            np.testing.assert_array_equal(got[m], getattr(tr, m), err_msg=m)
    raw = scipy.io.loadmat(path)
    assert raw["trials"].shape == (1, 3), "a 1 x n cell array"
    assert raw["trials"][0, 0]["q"][0, 0].shape == (exp.trials[0].t.size, 3), "K x 3"
    assert raw["trials"][0, 0]["t"][0, 0].shape == (exp.trials[0].t.size, 1), "K x 1"


def test_to_pandas_is_tidy():
    pd = pytest.importorskip("pandas")
    exp = experiment(n=2, coordinate="direct")
    df = export.to_pandas(exp)
    assert list(df.columns) == ["iteration", "t", "quantity", "joint", "value", "unit"]
    k = sum(tr.t.size for tr in exp.trials)
    assert len(df) == k * (len(JOINT_FIELDS) * 3 + 3 + 6 + 5)
    sel = df[(df.quantity == "tau") & (df.joint == 1) & (df.iteration == 2)]
    np.testing.assert_array_equal(sel["value"], exp.trials[1].tau[:, 0], err_msg="tau1, it 2")
    np.testing.assert_array_equal(sel["t"], exp.trials[1].t, err_msg="t, it 2")
    assert set(sel["unit"]) == {"N"}
    lam = df[df.quantity == "lambda"]
    assert set(lam["joint"]) == {1} and set(lam["unit"]) == {"-"}
    theta = df[df.quantity == "theta_3"]
    assert theta["joint"].isna().all() and len(theta) == k
    assert pd.api.types.is_integer_dtype(df["iteration"])
    wide = df[df.iteration == 1].pivot_table(index="t", columns=["quantity", "joint"],
                                             values="value")
    np.testing.assert_array_equal(wide[("q", 3)].to_numpy(), exp.trials[0].q[:, 2])


def test_to_pandas_without_pandas(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_pandas(name, *args, **kwargs):
        if name == "pandas" or name.startswith("pandas."):
            raise ImportError("No module named 'pandas'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pandas)
    with pytest.raises(OptionalDependencyError, match=r"needs the optional package `pandas`"
                                                      r".*pip install 'pinilc\[pandas\]'"):
        export.to_pandas(experiment(n=1))


def test_bad_inputs(tmp_path):
    with pytest.raises(InvalidParameterError, match="`experiment`"):
        export.to_csv(Experiment(scenario=Scenario.paper()), tmp_path)
    with pytest.raises(InvalidParameterError, match="`per_iteration`"):
        export.to_csv(experiment(n=1), tmp_path, per_iteration="yes")
    bad = experiment(n=1)
    bad.trials[0].q = bad.trials[0].q[:-1]
    with pytest.raises(ResultFormatError, match=r"iteration 1: `q` has shape"):
        export.time_series(bad)
    with pytest.raises(InvalidParameterError, match="`coordinate`"):
        export.joint_units("polar")


def test_experiment_methods_delegate_to_export(tmp_path):
    from pinilc.sim.scenario import Scenario
    from pinilc.sim.simulate import run_experiment

    exp = run_experiment(Scenario.paper().replace(iterations=1, duration=0.02, output_rate=500.0))
    paths = exp.to_csv(tmp_path / "csv")
    assert paths and all(p.exists() for p in paths)
    assert exp.to_mat(tmp_path / "run.mat").exists()
    fig = exp.plot("control_input")
    assert fig.axes


def test_export_command_writes_csv_and_mat(tmp_path, capsys):
    import scipy.io

    from pinilc.cli import main
    from pinilc.sim.scenario import Scenario
    from pinilc.sim.simulate import run_experiment

    run = tmp_path / "run"
    run_experiment(Scenario.paper().replace(iterations=2, duration=0.02,
                                            output_rate=500.0)).save(run)
    assert main(["export", str(run)]) == 2
    assert "--csv" in capsys.readouterr().err
    assert main(["export", str(run), "--csv", str(tmp_path / "csv"), "--per-iteration",
                 "--mat", str(tmp_path / "run.mat")]) == 0
    assert len(list((tmp_path / "csv").glob("*.csv"))) == 2
    assert scipy.io.loadmat(tmp_path / "run.mat")
