"""A saved result's metrics.json and metrics.csv are checked against the trials they
summarise; the control rate and the cutoffs and frequencies are checked against the trial's
duration and the controller's grid."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from test_result_integrity import TINY, fake, restamp

from pinilc import cli
from pinilc.errors import ResultFormatError, ScenarioError
from pinilc.sim.results.experiment import Experiment
from pinilc.sim.scenario import Scenario


@pytest.fixture
def run(tmp_path):
    exp = fake(Scenario.paper().replace(**TINY))
    return exp, exp.save(tmp_path / "run")


def _edit_json(d, change):
    doc = json.loads((d / "metrics.json").read_text())
    change(doc)
    (d / "metrics.json").write_text(json.dumps(doc, indent=1))
    restamp(d)


def _edit_csv(d, change):
    lines = (d / "metrics.csv").read_text().splitlines()
    change(lines)
    (d / "metrics.csv").write_text("\n".join(lines) + "\n")
    restamp(d)


def _next_up(doc):
    row = doc["rows"][4]  # trial 2, joint 2
    row["rms_e"] = math.nextafter(row["rms_e"], math.inf)


def _csv_value(lines):
    cells = lines[1].split(",")
    cells[2] = repr(float(cells[2]) * 2)
    lines[1] = ",".join(cells)


TAMPER = {
    "one-ulp": (lambda d: _edit_json(d, _next_up),
                r"metrics\.json: rms_e of trial 2, joint 2 is 1\.0000000000000002, trials\.npz "
                r"holds 1\.0: the metrics do not match the trials they summarise"),
    "max_abs_e": (lambda d: _edit_json(d, lambda doc: doc["rows"][0].update(max_abs_e=0.001)),
                  r"metrics\.json: max_abs_e of trial 1, joint 1 is 0\.001, trials\.npz holds"),
    "status": (lambda d: _edit_json(d, lambda doc: doc["rows"][3].update(status="diverged")),
               r"metrics\.json: gives trial 2 the status 'diverged', summary\.json 'ok'"),
    "row-dropped": (lambda d: _edit_json(d, lambda doc: doc["rows"].pop()),
                    r"metrics\.json: holds 5 rows; the result's 2 trial\(s\) of 3 joints have 6"),
    "rows-swapped": (lambda d: _edit_json(d, lambda doc: doc["rows"].reverse()),
                     r"metrics\.json: row 1 is of iteration 2, joint 3; expected iteration 1, "
                     r"joint 1"),
    "a-string": (lambda d: _edit_json(d, lambda doc: doc["rows"][2].update(rms_edot="1.0")),
                 r"metrics\.json: row 3 is .*, expected integer iteration and joint, numbers"),
    "coordinate": (lambda d: _edit_json(d, lambda doc: doc.update(coordinate="direct")),
                   r"metrics\.json: coordinate is 'direct', the scenario's is 'screw_angle'"),
    "units": (lambda d: _edit_json(d, lambda doc: doc["units"]["joint1"].update(e="m")),
              r"metrics\.json: units is .*, the scenario's is"),
    "run-id": (lambda d: _edit_json(d, lambda doc: doc.update(run_id="0" * 32)),
               r"metrics\.json: is of run '0{32}', the summary of run [0-9a-f]{32}"),
    "csv-value": (lambda d: _edit_csv(d, _csv_value),
                  r"metrics\.csv: max_abs_e of trial 1, joint 1 is .*, trials\.npz holds"),
    "csv-row-added": (lambda d: _edit_csv(d, lambda lines: lines.append(lines[-1])),
                      r"metrics\.csv: row 7 is of iteration 2, joint 3; expected iteration 3"),
}


@pytest.mark.parametrize("tamper", list(TAMPER), ids=list(TAMPER))
def test_metrics_that_differ_from_the_trials_are_refused_in_one_line(run, tamper, capsys):
    exp, d = run
    assert Experiment.load(d).iterations == 2  # as saved: loads
    change, match = TAMPER[tamper]
    change(d)
    with pytest.raises(ResultFormatError, match=match):
        Experiment.load(d)
    assert cli.main(["export", str(d), "--csv", str(d.parent / "csv")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert not (d.parent / "csv").exists(), "nothing exported from a refused result"


def test_non_finite_metrics_of_a_diverged_trial_load_and_are_compared(tmp_path):
    exp = fake(Scenario.paper().replace(**TINY))
    last = exp.trials[-1]
    last.status, last.message = "diverged", "iteration 2: left the bounds"
    last.max_abs_e = np.array([np.nan, np.inf, 1.0])
    exp.status, exp.message = "diverged", last.message
    d = exp.save(tmp_path / "run")
    back = Experiment.load(d)
    assert np.isnan(back.trials[-1].max_abs_e[0]) and back.trials[-1].max_abs_e[1] == np.inf
    _edit_json(d, lambda doc: doc["rows"][4].update(max_abs_e=1e308))
    with pytest.raises(ResultFormatError, match=r"max_abs_e of trial 2, joint 2 is 1e\+308, "
                                                r"trials\.npz holds inf"):
        Experiment.load(d)


BASE = dict(duration=0.2, dt=5e-5, iterations=2)


def _refused(key, **changes):
    with pytest.raises(ScenarioError) as e:
        Scenario.paper().replace(**BASE, **changes)
    text = str(e.value)
    assert text.startswith(f"`{key}` = ") and "\n" not in text, text
    return text


def test_a_control_period_beyond_the_trial_or_below_dt_is_refused_with_the_range():
    for rate in (1e-9, 4.0, 3e4):  # periods 1e9 s and 0.25 s > 0.2 s; 33 us < dt
        text = _refused("control_rate", control_rate=rate)
        assert "5 Hz <= control_rate <= 20000 Hz" in text and "in 1..4000" in text, text
    assert "1e-09" in _refused("control_rate", control_rate=1e-9)
    assert "(here 1/(control_rate dt) = 6666.66" in _refused("control_rate", control_rate=3.0)
    for rate in (5.0, 20000.0, 1000.0):  # one sample per trial, every step, 20 steps
        assert Scenario.paper().replace(**BASE, control_rate=rate).control_rate == rate


def test_control_rate_1e_9_is_refused_by_simulate_before_any_work(tmp_path, capsys):
    out = tmp_path / "out"
    code = cli.main(["simulate", "paper", "--set", "duration=0.2", "--set", "control_rate=1e-9",
                     "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "control_rate" in err and "Traceback" not in err, err
    assert not out.exists()


def test_cutoffs_and_frequencies_above_the_nyquist_rate_of_the_controllers_grid():
    sampled = dict(control_rate=1000.0)  # Nyquist 500 Hz
    text = _refused("q_filter_cutoff", q_filter_cutoff=500.5, **sampled)
    assert "at most the Nyquist rate 1/(2 T) = 500 Hz" in text and "0.001 s" in text, text
    assert "10000 Hz" in _refused("q_filter_cutoff", q_filter_cutoff=1e4 + 1)  # dt = 50 us
    for key, value, more in (
            ("feedforward_cutoff", 501.0, dict(learned_feedforward="model")),
            ("servo_bandwidth", [20.0, 600.0, 0.0], {}),
            ("trajectory_frequency", [1.0, 700.0, 1.0], dict(trajectory="sine"))):
        text = _refused(key, **{key: value}, **more, **sampled)
        assert "at most the Nyquist rate 1/(2 T) = 500 Hz" in text, text
    ok = Scenario.paper().replace(**BASE, **sampled, q_filter_cutoff=500.0,
                                  servo_bandwidth=[500.0, 5.0, 0.0], trajectory="sine",
                                  trajectory_frequency=[1.0, 400.0, 1.0])
    assert ok.q_filter_cutoff == 500.0 and ok.trajectory_frequency[1] == 400.0
    # the learned feedforward off (the paper's arm): its cutoff is not read
    assert Scenario.paper().replace(**BASE, control_rate=20.0).feedforward_cutoff == 20.0
