"""The learned state of pinilc.ServoController and ``pinilc learn``: the state never misleads
(one identity of every key that changes what the controller computes, a digest over all of it,
every field checked, damage refused) and ``learn`` never destroys or double-commits."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from pinilc import cli
from pinilc.errors import InvalidParameterError, PinilcError, ResultFormatError
from pinilc.sim.runtime import learned_state
from pinilc.sim.runtime.controller import ServoController
from pinilc.sim.runtime.loop import BuiltinPlant
from pinilc.sim.scenario import SCENARIO_KEYS, Scenario

#: a short sampled controller whose trials run to their end (as tests/test_runtime.py's SAFE)
SAFE = dict(duration=0.3, dt=5e-5, control_rate=2000.0, disturbance_amplitude=0.0,
            servo_law="implicit")


def _logged_trial(ctrl, plant):
    """Run one trial of ``ctrl`` on ``plant`` and return its log."""
    from pinilc.sim.runtime.log_learning import TrialLog

    q0, v0, _ = ctrl.desired(0.0)
    plant.reset(q0, v0)
    ctrl.start_trial()
    rows = []
    for j in range(ctrl.samples):
        tj = j * ctrl.period
        qj, vj = plant.q.copy(), plant.v.copy()
        uj = ctrl.step(tj, qj, vj)
        plant.advance(uj, ctrl.hold)
        rows.append((tj, qj, vj, uj))
    ctrl.end_trial()
    t, q, qd, u = (np.array(x) for x in zip(*rows))
    return TrialLog(t=t, q=q, v=qd, u=u, units={k: list(v) for k, v in ctrl.units.items()})


@pytest.fixture(scope="module")
def learnt(tmp_path_factory):
    """A state after trial 1 (``state.npz``) and the log of trial 2 (``trial2.csv``)."""
    d = tmp_path_factory.mktemp("learnt")
    sc = Scenario.paper().replace(**SAFE)
    ctrl = ServoController.from_scenario(sc)
    plant = BuiltinPlant.from_scenario(sc)
    _logged_trial(ctrl, plant)
    ctrl.save(d / "state.npz")
    _logged_trial(ctrl, plant).write_csv(d / "trial2.csv")
    return d, sc, ctrl


def _copy(learnt, tmp_path):
    d = learnt[0]
    for name in ("state.npz", "trial2.csv"):
        shutil.copy(d / name, tmp_path / name)
    return tmp_path / "state.npz", tmp_path / "trial2.csv"


# ------------------------------------------------------------------ pinilc learn: the paths
@pytest.mark.parametrize("case", ["out_is_table", "table_is_state", "table_folder_missing",
                                  "out_is_log"])
def test_learn_refuses_an_output_that_would_destroy_an_input(learnt, tmp_path, case, capsys):
    state, log = _copy(learnt, tmp_path)
    before_state, before_log = state.read_bytes(), log.read_bytes()
    other = tmp_path / "new.npz"
    extra = {"out_is_table": ["--out", str(other), "--table", str(other)],
             "table_is_state": ["--table", str(state)],
             "table_folder_missing": ["--table", str(tmp_path / "missing" / "next.csv")],
             "out_is_log": ["--out", str(log), "--overwrite"]}[case]
    code = cli.main(["learn", str(log), "--state", str(state), *extra])
    err = capsys.readouterr().err
    assert code == 2, err
    assert state.read_bytes() == before_state and log.read_bytes() == before_log
    assert not other.exists() and not (tmp_path / "missing").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["state.npz", "trial2.csv"]
    assert err.count("\n") == 1 and "Traceback" not in err


def test_learn_refuses_the_same_log_twice_naming_its_trial(learnt, tmp_path, capsys):
    state, log = _copy(learnt, tmp_path)
    assert cli.main(["learn", str(log), "--state", str(state)]) == 0  # in place: O == S
    out = capsys.readouterr().out
    assert out.count(f"wrote {state}") == 1 and " and " not in out.splitlines()[-1]
    learnt_once = state.read_bytes()
    assert ServoController.load(state).learnt_logs[0]["trial"] == 2
    # the same data in another format is the same log
    from pinilc.sim.runtime.log_learning import read_log

    again = read_log(log)
    np.savez(tmp_path / "trial2.npz", t=again.t, q=again.q, v=again.v, u=again.u)
    for path in (log, tmp_path / "trial2.npz"):
        code = cli.main(["learn", str(path), "--state", str(state)])
        err = capsys.readouterr().err
        assert code == 2 and "already learnt as trial 2" in err, err
        assert state.read_bytes() == learnt_once
    assert ServoController.load(state).iteration == 2


def test_learn_writes_the_table_then_the_state_and_names_both(learnt, tmp_path, capsys):
    state, log = _copy(learnt, tmp_path)
    out, table = tmp_path / "after2.npz", tmp_path / "next.csv"
    assert cli.main(["learn", str(log), "--state", str(state), "--out", str(out), "--table",
                     str(table)]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == f"wrote {table} and {out}"
    assert ServoController.load(out).iteration == 2 and table.stat().st_size > 0
    # an existing output other than the state needs --overwrite
    code = cli.main(["learn", str(log), "--state", str(state), "--out", str(out)])
    assert code == 2 and "--overwrite" in capsys.readouterr().err


def test_learn_passes_force_and_units_factor_on(learnt, tmp_path, capsys):
    """A log without units whose commands are 1000 x the controller's is refused unless
    --force, or a --units-factor above the ratio."""
    from pinilc.sim.runtime.log_learning import read_log

    state, log = _copy(learnt, tmp_path)
    before = state.read_bytes()
    raw = read_log(log)
    milli = tmp_path / "trial2_mN.npz"
    np.savez(milli, t=raw.t, q=raw.q, v=raw.v, u=raw.u * 1000.0)
    assert cli.main(["learn", str(milli), "--state", str(state)]) == 2
    assert "units" in capsys.readouterr().err and state.read_bytes() == before
    for extra in (["--force"], ["--units-factor", "1e4"]):
        out = tmp_path / f"out{len(extra)}.npz"
        assert cli.main(["learn", str(milli), "--state", str(state), "--out", str(out),
                         *extra]) == 0, capsys.readouterr().err
        assert ServoController.load(out).iteration == 2
    assert cli.main(["learn", str(milli), "--state", str(state), "--units-factor", "0"]) == 2
    assert state.read_bytes() == before


def test_learn_exits_3_when_the_state_cannot_be_written_after_the_table(learnt, tmp_path,
                                                                        monkeypatch, capsys):
    from pinilc.errors import OutputError

    state, log = _copy(learnt, tmp_path)
    before = state.read_bytes()

    def full(path, data):
        raise OutputError(path, "cannot be written: no space left on the device")

    monkeypatch.setattr(learned_state, "write", full)
    table = tmp_path / "next.csv"
    code = cli.main(["learn", str(log), "--state", str(state), "--table", str(table)])
    captured = capsys.readouterr()
    assert code == 3, captured.err
    assert captured.out.strip() == f"wrote {table}" and table.exists()
    assert state.read_bytes() == before


# ------------------------------------------------------------------ the identity
@pytest.fixture(scope="module")
def saved(tmp_path_factory, learnt):
    """The state of ``learnt`` (trial 1 of SAFE)."""
    return learnt[0] / "state.npz", learnt[1]


@pytest.mark.parametrize("change, word", [
    (dict(servo_law="zoh"), "servo_law: the file has 'implicit', this controller 'zoh'"),
    (dict(sign="tanh"), "sign: the file has 'exact', this controller 'tanh'"),
    (dict(adaptation="leakage", leakage=0.1),
     "adaptation: the file has 'plain', this controller 'leakage'"),
    (dict(pitch=0.004), "pitch: the file has 0.005, this controller 0.004"),
    (dict(friction=0.19), "friction: the file has 0.15, this controller 0.19"),
    (dict(lambda_up=0.3064), "lambda_up: the file has None, this controller 0.3064"),
])
def test_a_state_is_refused_by_a_controller_of_other_settings(saved, change, word):
    path, sc = saved
    with pytest.raises(InvalidParameterError) as e:
        ServoController.load(path, sc.replace(**change))
    assert word in str(e.value) and "\n" not in str(e.value)


def _plants():
    """Other plants, each at another integration step too (the same control rate)."""
    cases = [dict(dt=1e-4), dict(dt=2.5e-5),
             dict(plant_mass_scale=[1.3, 0.8, 1.1], dt=1e-4),
             dict(plant_friction_scale=1.2, dt=2.5e-5),
             dict(plant_damping=[0.5, 0.0, 0.0], scheme="explicit", dt=1e-4),
             dict(seed=3, disturbance_amplitude=1.0, dt=2.5e-5),
             dict(iterations=9, output_rate=500.0, engine="pinocchio", dt=1e-4)]
    try:
        import mujoco  # noqa: F401
        cases.append(dict(plant="mujoco", dt=1e-4))
    except ImportError:  # pragma: no cover - the mujoco extra is not installed
        pass
    return cases


@pytest.mark.parametrize("change", _plants(), ids=lambda c: ",".join(c))
def test_a_state_moves_between_plants_and_integration_steps(saved, change):
    path, sc = saved
    ref = ServoController.load(path, sc)
    moved = ServoController.load(path, sc.replace(**change))
    assert moved.iteration == ref.iteration == 1
    rows_ref = np.arange(ref.samples) * ref.hold
    rows = np.arange(moved.samples) * moved.hold
    np.testing.assert_array_equal(moved.committed()[0][rows], ref.committed()[0][rows_ref])
    np.testing.assert_array_equal(moved.committed()[1], ref.committed()[1])
    assert moved.identity() == ref.identity()


def test_the_identity_holds_every_controller_key_and_no_other():
    roles = {spec.role for spec in SCENARIO_KEYS.values()}
    assert roles == {"controller", "plant", "run"}
    for name, spec in SCENARIO_KEYS.items():
        if name.startswith("plant_"):
            assert spec.role == "plant", name
    for name in ("dt", "iterations", "output_rate", "engine", "name"):
        assert SCENARIO_KEYS[name].role == "run", name
    for name in ("plant", "disturbance_amplitude", "seed", "mujoco_integrator"):
        assert SCENARIO_KEYS[name].role == "plant", name
    for name in ("servo_law", "sign", "adaptation", "pitch", "radius", "lambda_up", "friction",
                 "thread_angle", "control_rate", "controller", "kp", "coordinate", "m2"):
        assert SCENARIO_KEYS[name].role == "controller", name
    sc = Scenario.paper().replace(**SAFE, plant_payload_mass=0.2, plant_coulomb=[1.0])
    assert set(sc.plant_only) <= {k for k, s in SCENARIO_KEYS.items() if s.role == "plant"}
    keys = ServoController.from_scenario(sc).identity()["keys"]
    assert set(keys) == {k for k, s in SCENARIO_KEYS.items() if s.role == "controller"}


def test_a_trajectory_file_counts_by_its_content_not_its_path(tmp_path):
    from pinilc.sim.trajectories.motion import PaperTrajectory

    t = np.linspace(0.0, 0.5, 501)
    q = PaperTrajectory().position(t)
    ids = []
    for folder, bump in (("a", 0.0), ("b", 0.0), ("c", 1e-3)):
        (tmp_path / folder).mkdir()
        path = tmp_path / folder / "q_d.csv"
        np.savetxt(path, np.column_stack([t, q + bump]), delimiter=",")
        ids.append(ServoController.from_scenario(
            Scenario.paper().replace(**SAFE, trajectory=str(path))).identity())
    assert ids[0]["keys"]["trajectory"] == learned_state.FILE_VALUE
    assert ids[0] == ids[1]
    assert learned_state.differences(ids[2], ids[0]) == [
        f"trajectory_sha256: the file has {ids[0]['trajectory_sha256']!r}, this controller "
        f"{ids[2]['trajectory_sha256']!r}"]


# ------------------------------------------------------------------ hand-edited files
def _rewrite(src, dst, edit=None, arrays=None):
    """Write ``src``'s state to ``dst`` with ``edit(meta)`` applied to its metadata and the
    arrays replaced by ``arrays``, the digest made anew: a file only the checks can refuse."""
    with np.load(src) as f:
        meta = json.loads(f["meta"].tobytes())
        mem, state = f["mem"], f["state"]
    mem, state = (arrays or {}).get("mem", mem), (arrays or {}).get("state", state)
    if edit is not None:
        edit(meta)
    meta["digest"] = learned_state.digest(meta, np.asarray(mem).real, np.asarray(state).real)
    np.savez_compressed(dst, meta=np.frombuffer(json.dumps(meta).encode(), np.uint8), mem=mem,
                        state=state)
    return dst


def _set(path, value):
    def edit(meta):
        *outer, last = path
        d = meta
        for k in outer:
            d = d[k]
        if value is KeyError:
            del d[last]
        else:
            d[last] = value
    return edit


def _mem(saved):
    with np.load(saved[0]) as f:
        return f["mem"]


EDITS = {
    "iteration_negative": (_set(["iteration"], -5), None, "iteration is -5"),
    "iteration_text": (_set(["iteration"], "3"), None, "iteration is '3'"),
    "iteration_float": (_set(["iteration"], 1.0), None, "iteration is 1.0"),
    "one_row_memory": (None, lambda m: {"mem": m[:1]}, "array 'mem' has shape (1, 5)"),
    "one_row_identity": (_set(["identity", "memory_shape"], [1, 5]), lambda m: {"mem": m[:1]},
                         "identity.memory_shape is [1, 5]"),
    "nan_memory": (None, lambda m: {"mem": np.where(np.arange(m.size).reshape(m.shape) == 7,
                                                    np.nan, m)}, "not finite"),
    "huge_memory": (None, lambda m: {"mem": m + 1e300}, "beyond"),
    "complex_memory": (None, lambda m: {"mem": m.astype(complex)}, "complex128"),
    "no_iteration": (_set(["iteration"], KeyError), None, "lacks the field(s) iteration"),
    "no_servo_law": (_set(["identity", "keys", "servo_law"], KeyError), None,
                     "lacks the key(s) servo_law"),
    "no_identity": (_set(["identity"], KeyError), None, "lacks the field(s) identity"),
    "samples_float": (_set(["identity", "samples"], 600.5), None, "identity.samples is 600.5"),
    "logs_object": (_set(["logs"], {}), None, "logs is {}"),
    "log_bad": (_set(["logs"], [{"trial": 1, "sha256": "x", "name": "a"}]), None,
                "logs[0].sha256 is 'x'"),
    "scenario_number": (_set(["scenario"], 5), None, "scenario is 5"),
    "robot_list": (_set(["identity", "robot"], []), None, "identity.robot is []"),
    "schema_text": (_set(["schema"], "2"), None, "schema '2'"),
    "extra_field": (_set(["note"], "x"), None, "does not have: note"),
}


@pytest.mark.parametrize("name", list(EDITS))
def test_hand_edited_metadata_is_refused_in_one_line(saved, tmp_path, name):
    edit, arrays, words = EDITS[name]
    # the same way of writing, without the edit, loads
    ok = ServoController.load(_rewrite(saved[0], tmp_path / "same.npz"), saved[1])
    assert ok.iteration == 1
    path = _rewrite(saved[0], tmp_path / "edited.npz", edit,
                    arrays(_mem(saved)) if arrays else None)
    with pytest.raises(ResultFormatError) as e:
        ServoController.load(path, saved[1])
    text = str(e.value)
    assert words in text and "\n" not in text and text.startswith(str(path)), text


def test_an_edited_field_without_a_new_digest_is_refused(saved, tmp_path):
    """The digest covers the metadata: a valid-looking edit of any field is refused."""
    with np.load(saved[0]) as f:
        meta = json.loads(f["meta"].tobytes())
        mem, state = f["mem"], f["state"]
    for field, value in (("iteration", 7), ("logs", [])):
        edited = dict(meta, **{field: value})
        if field == "logs":
            edited["identity"] = dict(meta["identity"], law="ArimotoILC")
        path = tmp_path / f"{field}.npz"
        np.savez_compressed(path, meta=np.frombuffer(json.dumps(edited).encode(), np.uint8),
                            mem=mem, state=state)
        with pytest.raises(ResultFormatError, match="do not match their digest"):
            ServoController.load(path)


def test_a_header_announcing_a_huge_array_is_refused_before_its_data(saved, tmp_path):
    import zipfile

    path = tmp_path / "huge.npz"
    with np.load(saved[0]) as f, zipfile.ZipFile(path, "w") as z:
        z.writestr("meta.npy", _npy(f["meta"]))
        header = ("{'descr': '<f8', 'fortran_order': False, 'shape': (1099511627776, 5), }"
                  .ljust(117) + "\n").encode()
        z.writestr("mem.npy", b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header
                   + bytes(16))
        z.writestr("state.npy", _npy(f["state"]))
    with pytest.raises(ResultFormatError, match="more numbers than a learned state holds"):
        ServoController.load(path)


def _npy(a) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


def test_a_state_that_is_not_finite_is_never_written(tmp_path):
    sc = Scenario.paper().replace(duration=0.05, dt=5e-4, control_rate=2000.0)
    ctrl = ServoController.from_scenario(sc)
    ctrl.law.mem[3, 1] = np.inf
    with pytest.raises(InvalidParameterError, match="not finite"):
        ctrl.save(tmp_path / "s.npz")
    assert list(tmp_path.iterdir()) == []


def test_a_log_is_recorded_once_and_one_per_trial(saved, tmp_path):
    ctrl = ServoController.load(saved[0], saved[1])
    assert ctrl.learnt_logs == () and ctrl.learnt_as("0" * 64) is None
    ctrl.record_log("0" * 64, "trial1.csv")
    with pytest.raises(InvalidParameterError, match="learnt as trial 1"):
        ctrl.record_log("0" * 64, "again.csv")
    with pytest.raises(InvalidParameterError, match="one log per trial"):
        ctrl.record_log("1" * 64, "other.csv")
    back = ServoController.load(ctrl.save(tmp_path / "s.npz"))
    assert back.learnt_logs == ({"trial": 1, "sha256": "0" * 64, "name": "trial1.csv"},)
    assert back.learnt_as("0" * 64) == 1


def test_an_old_schema_file_is_refused_naming_what_it_lacks(saved, tmp_path):
    """Schema 1 as it was written: meta without the controller's settings, the logs or a
    digest over the metadata; the memory at every integration step."""
    import hashlib

    ctrl = ServoController.load(saved[0], saved[1])
    mem, state = ctrl.committed()
    sc = ctrl.scenario
    identity = dict(robot=ctrl.identity()["robot"],
                    trajectory_sha256=hashlib.sha256(ctrl._setup.table.tobytes()).hexdigest(),
                    control_rate=float(sc.control_rate), dt=float(sc.dt),
                    duration=float(sc.duration), law=type(ctrl.law).__name__,
                    controller=sc.controller, memory_shape=list(mem.shape),
                    state_size=int(state.size))
    h = hashlib.sha256(np.ascontiguousarray(mem).tobytes())
    h.update(np.ascontiguousarray(state).tobytes())
    meta = dict(format="pinilc-learned-state", schema=1, iteration=1, identity=identity,
                scenario=sc.to_toml(), digest=h.hexdigest())
    path = tmp_path / "old.npz"
    np.savez_compressed(path, meta=np.frombuffer(json.dumps(meta).encode(), np.uint8), mem=mem,
                        state=state)
    with pytest.raises(ResultFormatError) as e:
        ServoController.load(path, sc)
    text = str(e.value)
    assert "schema 1" in text and "lacks" in text and "\n" not in text
    for what in ("servo_law", "sign", "adaptation", "logs", "digest over its metadata"):
        assert what in text, what


# ------------------------------------------------------------------ temporaries, damage
def test_a_temporary_of_a_killed_save_is_removed_by_the_next_save(saved, tmp_path):
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    dead = child.pid
    path = tmp_path / "learned.npz"
    stale = tmp_path / f".learned.npz.pinilc-{dead}-0123456789abcdef.part"
    live = tmp_path / f".learned.npz.pinilc-{os.getpid()}-fedcba9876543210.part"
    mine = tmp_path / ".learned.npz.999999-abc.part"  # a user's file of a similar name
    for p in (stale, live, mine):
        p.write_bytes(b"half a state")
    ServoController.load(saved[0], saved[1]).save(path)
    assert not stale.exists()
    assert live.exists() and mine.exists()
    assert ServoController.load(path).iteration == 1


def test_a_thousand_damaged_files_are_refused_or_load_exactly(tmp_path):
    """Random flips, overwrites, truncations and insertions of a small state file: each is
    refused with a pinilc error, or loads arrays equal to the original's; nothing else."""
    sc = Scenario.paper().replace(duration=0.05, dt=5e-4, output_rate=1000.0,
                                  control_rate=2000.0, servo_law="implicit")
    ctrl = ServoController.from_scenario(sc)
    rng = np.random.default_rng(20261219)
    rows = np.arange(ctrl.samples) * ctrl.hold
    ctrl.law.mem[rows] = rng.normal(size=(rows.size, ctrl.law.mem.shape[1]))
    ctrl.law.state[:] = rng.normal(size=ctrl.law.state.size)
    ctrl.iteration = 3
    ctrl.record_log("ab" * 32, "trial3.csv")
    original = ctrl.state_bytes()
    ref = ctrl.committed()
    path = tmp_path / "s.npz"
    refused = loaded = 0
    for _ in range(1000):
        data = bytearray(original)
        kind = rng.integers(4)
        pos = int(rng.integers(len(data)))
        if kind == 0:
            data[pos] ^= 1 << int(rng.integers(8))
        elif kind == 1:
            data[pos] = int(rng.integers(256))
        elif kind == 2:
            del data[pos:]
        else:
            data[pos:pos] = rng.bytes(int(rng.integers(1, 17)))
        path.write_bytes(bytes(data))
        try:
            got = ServoController.load(path, sc)
        except PinilcError as e:
            assert "\n" not in str(e)
            refused += 1
            continue
        loaded += 1
        assert got.iteration == 3 and got.learnt_logs == ctrl.learnt_logs
        np.testing.assert_array_equal(got.committed()[0], ref[0])
        np.testing.assert_array_equal(got.committed()[1], ref[1])
    assert refused + loaded == 1000 and refused > 500
