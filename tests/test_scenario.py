"""Tests of pinilc.sim.scenario: loading, flattening, overrides, validation, round trips."""

from __future__ import annotations

import dataclasses
import math
import re
import warnings
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from planar_arm import planar_urdf

from pinilc.errors import InvalidParameterError, ScenarioError
from pinilc.model.parameters import PAPER_ARM, ArmParameters
from pinilc.model.transmission import ScrewNut
from pinilc.sim.scenario import (
    SCENARIO_KEYS,
    TABLES,
    Scenario,
    describe_keys,
    load_scenario,
    parse_override,
    shipped_scenario_path,
)

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    tomllib = pytest.importorskip("tomli")

REPO = Path(__file__).resolve().parents[1]
LAMBDA_TOL = 1e-12  # [-] Lambda from the scenario vs Lambda from ScrewNut (same formula)


# ----------------------------------------------------------------------------- the paper
def test_paper_equals_shipped_file():
    assert load_scenario("paper") == Scenario.paper()
    assert Scenario.paper() == Scenario()


def test_paper_toml_ships_once():
    """The package data is the one paper.toml (scenarios/ holds no copy to drift)."""
    assert not (REPO / "scenarios" / "paper.toml").exists()
    with resources.as_file(shipped_scenario_path("paper")) as path:
        assert Scenario.from_toml(path) == Scenario.paper()


def test_paper_file_sets_every_key_in_its_table():
    """Every key of pinilc (a built-in law's own keys in its [controller.<law>] table) is in
    paper.toml, in its table; a law of another package is not (its keys are its own)."""
    data = tomllib.loads(shipped_scenario_path("paper").read_text())
    seen, tables = {}, set()

    def walk(table, keys):
        tables.add(table)
        for k, v in keys.items():
            if isinstance(v, dict):
                walk(f"{table}.{k}", v)
            else:
                seen[k] = table

    for table, keys in data.items():
        walk(table, keys)
    assert tables == set(TABLES), "paper.toml should use exactly the documented tables"
    optional = {k for k, s in SCENARIO_KEYS.items()
                if s.kind in ("optional_float", "optional_int", "names")}
    assert set(seen) == set(SCENARIO_KEYS) - optional
    for key, table in seen.items():
        assert SCENARIO_KEYS[key].table == table, f"{key} is in [{table}]"


def test_paper_values():
    s = Scenario.paper()
    assert (s.iterations, s.duration, s.controller) == (5, 4.0, "adaptive_ilc")
    assert s.kp == s.kd == (10.0, 10.0, 10.0)
    assert s.gamma == (15.0,) * 5
    assert (s.pitch, s.radius, s.thread_angle, s.friction) == (0.005, 0.016, 15.0, 0.15)
    assert s.arm_parameters() == ArmParameters.paper()
    assert s.screw() == ScrewNut.paper()
    assert s.disturbance_amplitude == 1.0
    assert s.n_steps == 80000 and s.output_stride == 20


def test_lambdas_from_eq4_and_overrides():
    s = Scenario.paper()
    up, down = s.lambdas()
    screw = ScrewNut.paper()
    np.testing.assert_allclose([up, down], [screw.lambda_up, screw.lambda_down], rtol=0,
                               atol=LAMBDA_TOL, err_msg="lambdas() vs ScrewNut eq. (4)")
    assert down > 0, "paper convention: Lambda_d positive"
    _, signed = s.replace(lambda_convention="signed").lambdas()
    np.testing.assert_allclose(signed, screw.lambda_down_printed, rtol=0, atol=LAMBDA_TOL,
                               err_msg="signed convention vs eq. (4) printed")
    forced = s.with_overrides(["lambda_up=0.3064", "lambda_down=0.1428"])
    assert forced.lambdas() == (0.3064, 0.1428)
    assert forced.replace(lambda_convention="signed").lambdas() == (0.3064, -0.1428)
    assert forced.with_overrides(["lambda_up=none"]).lambdas()[0] == up


# ----------------------------------------------------------------------------- overrides
@pytest.mark.parametrize("text, key, value", [
    ("kp=[5,5,5]", "kp", (5.0, 5.0, 5.0)),
    ("friction=0.19", "friction", 0.19),
    ("coordinate=direct", "coordinate", "direct"),
    ("coordinate = 'nut_position'", "coordinate", "nut_position"),
    ("name=my run", "name", "my run"),
    ("iterations=7", "iterations", 7),
    ("duration=8", "duration", 8.0),
    ("dt=5e-5", "dt", 5e-5),
    ("screw.pitch=0.004", "pitch", 0.004),
    ("lambda_down=NONE", "lambda_down", None),
], ids=["list", "float", "bare-string", "quoted", "spaces", "int", "int-as-float", "exponent",
        "table-prefix", "none"])
def test_override_values(text, key, value):
    s = Scenario.paper().with_overrides([text])
    assert getattr(s, key) == value
    assert type(getattr(s, key)) is type(value)


def test_overrides_last_wins_and_accepts_single_string():
    s = Scenario.paper().with_overrides(["seed=1", "seed=2"])
    assert s.seed == 2
    assert Scenario.paper().with_overrides("seed=3").seed == 3


def test_overrides_are_applied_together():
    # dt = 0.5 is only valid together with the longer duration.
    s = Scenario.paper().with_overrides(["dt=0.5", "duration=10", "output_rate=2"])
    assert (s.dt, s.duration, s.n_steps) == (0.5, 10.0, 20)


@pytest.mark.parametrize("text, match", [
    ("fricton=0.2", r"override 'fricton=0\.2'.*`fricton`.*did you mean 'friction'"),
    ("Kp=[1,1,1]", r"did you mean 'kp'"),
    ("kp=[5,5]", r"override 'kp=\[5,5\]'.*`kp` = \[5.0, 5.0\].*3 numbers \(one per joint"),
    ("kp=5,5,5", r"`kp` = '5,5,5'.*one number per joint"),
    ("iterations=5.0", r"`iterations` = 5\.0.*integer"),
    ("iterations=true", r"`iterations` = True.*integer"),
    ("friction=true", r"`friction` = True.*number"),
    ("friction=nan", r"`friction` = nan.*finite"),
    ("kp=[1,true,1]", r"`kp`.*one number per joint"),
    ("coordinate=screw", r"`coordinate` = 'screw'.*did you mean 'screw_angle'"),
    ("lambda_up=-1", r"`lambda_up` = -1.*> 0, or none"),
    ("friction=none", r"`friction` = 'none'"),
    ("screw.kp=[1,1,1]", r"`screw\.kp`.*table \[controller\]"),
    ("no equals sign", r"`override` = 'no equals sign'.*key=value"),
    ("name=", r"`name` = ''"),
    ("thread_angle=90", r"`thread_angle` = 90.*\(0, 90\)"),
    ("seed=-1", r"`seed` = -1.*0\.\.9223372036854775807"),
    ("iterations=0", r"`iterations` = 0.*1\.\.100000"),
    ("gamma=[1,1,1,1,-1]", r"`gamma`.*each >= 0"),
], ids=lambda x: x if len(x) < 20 else None)
def test_bad_overrides(text, match):
    with pytest.raises(ScenarioError, match=match):
        Scenario.paper().with_overrides([text])


def test_parse_override_rejects_multi_key_injection():
    key, value = parse_override("name=a\nfriction=1")
    assert (key, value) == ("name", "a\nfriction=1")


# ----------------------------------------------------------------------------- consistency
@pytest.mark.parametrize("changes, match", [
    ({"dt": 3e-4}, r"`dt` = 0\.0003.*integer number of steps"),
    ({"dt": 0.5}, r"`dt` = 0\.5.*duration/10"),
    ({"output_rate": 3000.0}, r"`output_rate` = 3000\.0.*multiple of dt"),
    ({"output_rate": 30000.0}, r"`output_rate` = 30000\.0.*multiple of dt"),
    ({"output_rate": 0.2}, r"`output_rate` = 0\.2.*at least 2 output samples"),
    ({"output_rate": 0.25}, r"`output_rate` = 0\.25.*> 1/duration = 0\.25 Hz"),
    ({"friction": 25.0}, r"`friction` = 25\.0.*jams"),
    ({"m1": 0}, r"`m1` = 0.*> 0 \[kg\]"),
])
def test_inconsistent_scenarios(changes, match):
    with pytest.raises(ScenarioError, match=match):
        Scenario.paper().replace(**changes)


def test_step_checks_accept_rounding():
    s = Scenario(duration=4.0, dt=4.0 / 30000.0, output_rate=1875.0)  # 1/1875 s = 4 steps
    assert (s.n_steps, s.output_stride) == (30000, 4)
    assert Scenario(dt=0.4, output_rate=2.5).n_steps == 10  # dt = duration / 10 exactly
    assert Scenario(dt=0.4, output_rate=0.5).output_stride == 5  # 2 samples: t = 0 and 2 s


def test_constructor_normalises_types():
    s = Scenario(kp=np.array([1, 2, 3]), iterations=np.int64(3), duration=np.float32(4.0),
                 gamma=[1, 2, 3, 4, 5])
    assert s.kp == (1.0, 2.0, 3.0) and isinstance(s.kp, tuple)
    assert type(s.iterations) is int and type(s.duration) is float
    assert hash(s) == hash(Scenario(kp=(1.0, 2.0, 3.0), iterations=3, gamma=(1, 2, 3, 4, 5)))


def test_scenario_error_is_a_value_error():
    with pytest.raises(ValueError):
        Scenario(iterations=-1)
    assert issubclass(ScenarioError, InvalidParameterError)


def test_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        Scenario.paper().kp = (1.0, 1.0, 1.0)


def test_replace_unknown_key():
    with pytest.raises(ScenarioError, match=r"`kpp`.*did you mean 'kp'"):
        Scenario.paper().replace(kpp=(1, 1, 1))


# ----------------------------------------------------------------------------- files
@pytest.mark.parametrize("text, match", [
    ("[screw]\nfriction = 'high'\n", r"{bad}: `friction` = 'high'.*number"),
    ("[arm]\nfriction = 0.1\n", r"bad\.toml: `friction`.*\[screw\].*not in \[arm\]"),
    ("friction = 0.1\n[screw]\nfriction = 0.2\n", r"bad\.toml: `friction`.*given once"),
    ("[scrw]\nfriction = 0.2\n", r"bad\.toml: `\[scrw\]`.*did you mean 'screw'"),
    ("[screw]\nfricton = 0.2\n", r"`fricton`.*in table \[screw\].*did you mean"),
    ("friction = \n", r"`path` = .*bad\.toml.*valid TOML"),
], ids=["bad value", "wrong table", "given twice", "unknown table", "unknown key", "not TOML"])
def test_file_errors_name_the_file(tmp_path, text, match):
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    with pytest.raises(ScenarioError, match=match.replace("{bad}", re.escape(str(bad)))):
        Scenario.from_toml(bad)


def test_missing_file_and_unknown_name_are_named(tmp_path):
    with pytest.raises(ScenarioError, match=r"`path` = .*missing\.toml"):
        Scenario.from_toml(tmp_path / "missing.toml")
    with pytest.raises(ScenarioError, match=r"`scenario` = 'papr'.*did you mean 'paper'"):
        load_scenario("papr")


def test_flat_file_and_mixed_tables(tmp_path):
    f = tmp_path / "flat.toml"
    f.write_text('controller = "pd"\nfriction = 0.19\nkp = [1, 2, 3]\n')
    s = load_scenario(f)
    assert (s.controller, s.friction, s.kp) == ("pd", 0.19, (1.0, 2.0, 3.0))
    assert s.m1 == PAPER_ARM["m1"], "missing keys take the defaults"
    f.write_text('friction = 0.19\n[experiment]\ncontroller = "pd"\n[controller]\nkp = [1, 2, 3]\n')
    assert load_scenario(f) == s


def test_controller_key_and_table_clash_is_explained(tmp_path):
    # TOML itself forbids a top-level key `controller` next to a table [controller].
    f = tmp_path / "clash.toml"
    f.write_text('controller = "pd"\n[controller]\nkp = [1, 2, 3]\n')
    hint = r"clash\.toml.*valid TOML.*put `controller = \.\.\.` in \[experiment\]"
    with pytest.raises(ScenarioError, match=hint):
        load_scenario(f)


def test_to_toml_round_trip_random(tmp_path):
    rng = np.random.default_rng(20240601)
    for k in range(20):
        s = Scenario(
            name=f"run {k} \"quoted\" \\ tab\t",
            controller=str(rng.choice(["pd", "pd_plus", "adaptive_ilc"])),
            iterations=int(rng.integers(1, 50)),
            kp=tuple(rng.uniform(0, 100, 3)), gamma=tuple(rng.uniform(0, 1e-3, 5)),
            friction=float(rng.uniform(0, 0.3)), sign_epsilon=float(10 ** rng.uniform(-9, -1)),
            lambda_up=None if k % 2 else float(rng.uniform(0.1, 1)),
            m1=float(rng.uniform(0.1, 10)), seed=int(rng.integers(0, 2**62)),
            coordinate=str(rng.choice(["screw_angle", "nut_position", "direct"])),
        )
        text = s.to_toml()
        assert Scenario.from_toml_string(text) == s, f"round trip {k} of\n{text}"
        path = tmp_path / f"s{k}.toml"
        path.write_text(text)
        assert Scenario.from_toml(path) == s
        assert Scenario.from_dict(s.to_dict()) == s


def test_to_dict_is_plain():
    d = Scenario.paper().to_dict()
    assert list(d) == list(SCENARIO_KEYS)
    assert d["kp"] == [10.0, 10.0, 10.0] and d["lambda_up"] is None


# ----------------------------------------------------------------------------- metadata
def test_keys_metadata_matches_fields():
    fields = {f.name: f.default for f in dataclasses.fields(Scenario)}
    assert list(SCENARIO_KEYS) == list(fields)
    for name, spec in SCENARIO_KEYS.items():
        assert spec.default == fields[name], name
        assert spec.table in TABLES, name
        assert spec.doc, name
        spec.check(spec.default)  # every default passes its own check


def test_describe_keys_table():
    text = describe_keys()
    lines = text.strip().splitlines()
    assert lines[0].startswith("| key | table | type | default | allowed | unit | meaning |")
    assert len(lines) == 2 + len(SCENARIO_KEYS)
    for line, name in zip(lines[2:], SCENARIO_KEYS, strict=True):
        assert line.startswith(f"| `{name}` |")
        assert line.count(" | ") == 6, line
    assert "| `dt` | experiment | float | `5e-05` |" in text
    assert "| `kp` | controller | floats (per joint) or 1 | `[10, 10, 10]` | >= 0 |" in text


def test_allowed_texts_are_sentences():
    assert SCENARIO_KEYS["thread_angle"].allowed == "a number in (0, 90) [deg]"
    assert SCENARIO_KEYS["iterations"].allowed == "an integer in 1..100000"
    assert math.isclose(SCENARIO_KEYS["sign_epsilon"].default, 1e-3)


def test_overrides_can_repair_a_file_that_is_invalid_alone(tmp_path):
    from pinilc.errors import ScenarioError
    from pinilc.sim.scenario import load_scenario

    bad = tmp_path / "bad.toml"
    bad.write_text('[screw]\nfriction = -1.0\n', encoding="utf-8")
    with pytest.raises(ScenarioError, match="friction"):
        load_scenario(bad)
    assert load_scenario(bad, ["friction=0.19"]).friction == 0.19
    # an override that does not repair it: the file's own error, naming the file
    with pytest.raises(ScenarioError, match="bad.toml"):
        load_scenario(bad, ["seed=3"])
    # a valid file: the override's own error, naming the override
    good = tmp_path / "good.toml"
    good.write_text('[screw]\nfriction = 0.15\n', encoding="utf-8")
    with pytest.raises(ScenarioError, match="override"):
        load_scenario(good, ["friction=-2"])
    broken = tmp_path / "broken.toml"
    broken.write_text("friction = = 1\n", encoding="utf-8")
    with pytest.raises(ScenarioError, match="TOML"):
        load_scenario(broken, ["friction=0.1"])


# ----------------------------------------------------------------------------- file paths
PLANAR_URDF = planar_urdf()


def _qd_csv(path: Path) -> Path:
    t = np.linspace(0.0, 5.0, 51)
    np.savetxt(path, np.column_stack([t, 0.1 * np.sin(t), 0.1 * np.cos(t)]), delimiter=",",
               header="t,j1,j2", comments="")
    return path


@pytest.fixture
def planar_dir(tmp_path):
    """A folder holding a 2-joint URDF, a q_d file for it and a scenario naming both relatively;
    the working directory is another, empty folder."""
    home = tmp_path / "scenario_home"
    home.mkdir()
    (home / "arm.urdf").write_text(PLANAR_URDF, encoding="utf-8")
    _qd_csv(home / "qd.csv")
    (home / "s.toml").write_text('[robot]\nrobot = "arm.urdf"\ntrajectory = "qd.csv"\n')
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    return home, elsewhere


@pytest.mark.parametrize("how", ["from_toml", "load_scenario"])
def test_relative_paths_in_a_file_are_taken_from_its_folder(planar_dir, monkeypatch, how):
    home, elsewhere = planar_dir
    monkeypatch.chdir(elsewhere)
    s = (Scenario.from_toml(home / "s.toml") if how == "from_toml"
         else load_scenario(str(home / "s.toml")))
    assert s.robot == str((home / "arm.urdf").resolve()), "URDF not taken from the file's folder"
    assert s.trajectory == str((home / "qd.csv").resolve()), "q_d not from the file's folder"
    assert s.n_joints == 2


def test_relative_path_in_a_file_ignores_the_working_directory(tmp_path, monkeypatch):
    """A q_d file next to the working directory, not next to the scenario, is not found."""
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "s.toml").write_text('[robot]\ntrajectory = "qd.csv"\n')
    _qd_csv(tmp_path / "qd.csv")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ScenarioError, match=r"s\.toml: `trajectory` = '.*a[/\\]qd\.csv'"):
        Scenario.from_toml(tmp_path / "a" / "s.toml")


def test_override_paths_are_taken_from_the_working_directory(planar_dir, monkeypatch):
    home, elsewhere = planar_dir
    (home / "plain.toml").write_text('[experiment]\nname = "x"\n')
    _qd_csv(elsewhere / "mine.csv")
    (elsewhere / "arm2.urdf").write_text(PLANAR_URDF, encoding="utf-8")
    monkeypatch.chdir(elsewhere)
    s = load_scenario(str(home / "plain.toml"), ["robot=arm2.urdf", "trajectory=mine.csv"])
    assert s.trajectory == str((elsewhere / "mine.csv").resolve())
    assert s.robot == str((elsewhere / "arm2.urdf").resolve())
    # the file's own relative paths still come from its folder when overrides are given
    s2 = load_scenario(str(home / "s.toml"), ["trajectory=mine.csv"])
    assert s2.robot == str((home / "arm.urdf").resolve())
    assert s2.trajectory == str((elsewhere / "mine.csv").resolve())


def test_stored_paths_are_absolute_so_a_saved_scenario_reloads_anywhere(planar_dir, tmp_path,
                                                                        monkeypatch):
    home, _ = planar_dir
    monkeypatch.chdir(home)
    s = Scenario.paper().replace(robot="arm.urdf", trajectory="qd.csv")
    assert Path(s.robot).is_absolute() and Path(s.trajectory).is_absolute()
    saved = tmp_path / "result"
    saved.mkdir()
    (saved / "scenario.toml").write_text(s.to_toml())
    monkeypatch.chdir(tmp_path)
    assert Scenario.from_toml(saved / "scenario.toml") == s


# ------------------------------------------------------------------- keys that do not apply
@pytest.mark.parametrize("changes, match", [
    ({"coordinate": "direct"}, r"`coordinate` = 'direct'.*'screw_angle' \(the default\).*no "
                               r"screw joint"),
    ({"coordinate": "nut_position"}, r"`coordinate` = 'nut_position'.*no screw joint"),
    ({"lambda_up": 0.3}, r"`lambda_up` = 0\.3.*none: Lambda is the screw-nut's"),
    ({"lambda_down": 0.1}, r"`lambda_down` = 0\.1.*none"),
    ({"lambda_convention": "signed"}, r"`lambda_convention` = 'signed'.*'paper' \(the default\)"),
    ({"plant_friction_scale": 1.2}, r"`plant_friction_scale` = 1\.2.*1\.0 \(the default\)"),
    ({"friction": 0.19}, r"`friction` = 0\.19.*screw-nut of screw_joint"),
    ({"pitch": 0.01}, r"`pitch` = 0\.01"),
    ({"lead_angle_mode": "exact"}, r"`lead_angle_mode` = 'exact'"),
    ({"m1": 3.0}, r"`m1` = 3\.0.*\[arm\] masses and lengths build the paper's arm"),
    ({"l2": 0.3}, r"`l2` = 0\.3.*\[arm\]"),
], ids=lambda x: "-".join(map(str, x)) if isinstance(x, dict) else None)
def test_screw_and_arm_keys_are_refused_on_a_urdf_robot_without_screw(planar_dir, changes,
                                                                       match):
    home, _ = planar_dir
    with pytest.raises(ScenarioError, match=match):
        Scenario.paper().replace(robot=str(home / "arm.urdf"), **changes)
    Scenario.paper().replace(**changes)  # the paper's arm has the screw: accepted


def test_coordinate_is_refused_on_the_ur5():
    from pinilc.model.robots import available_robots

    if available_robots().get("ur5") is None:
        pytest.skip("example-robot-data is not installed")
    with pytest.raises(ScenarioError, match=r"`coordinate` = 'direct'.*robot 'ur5' has no screw"):
        Scenario.paper().replace(robot="ur5", coordinate="direct")
    with pytest.raises(ScenarioError, match=r"`m2` = 1\.0.*robot 'ur5'"):
        Scenario.paper().replace(robot="ur5", m2=1.0)


@pytest.mark.parametrize("changes, match", [
    ({"lock": ["j1"]}, r"`lock` = \['j1'\].*none on the paper's arm"),
    ({"trajectory_center": [0.1]}, r"`trajectory_center` = \[0\.1\].*empty unless the "
                                   r"trajectory is 'sine'"),
    ({"trajectory_phase": [0.0, 1.0, 2.0]}, r"`trajectory_phase`.*trajectory = 'auto' here"),
    ({"adaptation": "projection", "controller": "pd"},
     r"`adaptation` = 'projection'.*'plain' for controller 'pd'"),
    ({"adaptation": "leakage", "controller": "regressor_ilc"}, r"`adaptation` = 'leakage'"),
    ({"mujoco_timestep": 1e-4}, r"`mujoco_timestep` = 0\.0001.*none unless plant = 'mujoco'"),
    ({"mujoco_integrator": "RK4"}, r"`mujoco_integrator` = 'RK4'.*'implicitfast' unless "
                                   r"plant = 'mujoco'"),
], ids=lambda x: "-".join(map(str, x)) if isinstance(x, dict) else None)
def test_keys_that_do_not_apply_are_refused(changes, match):
    with pytest.raises(ScenarioError, match=match):
        Scenario.paper().replace(**changes)


def test_keys_that_apply_are_accepted(planar_dir):
    home, _ = planar_dir
    s = Scenario.paper().replace(robot=str(home / "arm.urdf"), trajectory="sine",
                                 trajectory_center=[0.1], lock=[])
    assert s.trajectory_center == (0.1,)
    assert Scenario.paper().replace(adaptation="leakage", leakage=0.1).adaptation == "leakage"
    m = Scenario.paper().replace(plant="mujoco", mujoco_timestep=2.5e-5,
                                 mujoco_integrator="RK4")
    assert (m.plant, m.mujoco_timestep, m.mujoco_integrator) == ("mujoco", 2.5e-5, "RK4")
    m = Scenario.paper().replace(plant="mujoco", control_rate=1000.0, mujoco_timestep=1e-4)
    assert m.mujoco_timestep == 1e-4


@pytest.mark.parametrize("changes", [dict(mujoco_timestep=1e-4),  # 2 steps per dt = 5e-5 s
                                     dict(control_rate=1000.0, mujoco_timestep=3e-4)])
def test_a_mujoco_step_that_does_not_divide_the_control_period_is_refused(changes):
    """The loop advances MuJoCo round(period / timestep) steps per control period: a step
    that does not divide the period would run MuJoCo's clock away from the controller's."""
    with pytest.raises(ScenarioError, match=r"`mujoco_timestep`.*dividing the control period"
                       r".*drifts from the controller's"):
        Scenario.paper().replace(plant="mujoco", **changes)


# ----------------------------------------------------------------------------- integer bounds
@pytest.mark.parametrize("text, match", [
    ("encoder_counts=2147483649", r"`encoder_counts` = 2147483649.*0\.\.2147483648"),
    ("encoder_counts=100000000000000000000", r"`encoder_counts`"),
    ("seed=9223372036854775808", r"`seed` = 9223372036854775808.*0\.\.9223372036854775807"),
    ("control_delay=9", r"`control_delay` = 9.*0\.\.8"),
    ("observer_order=2", r"`observer_order` = 2.*0\.\.1"),
    ("iterations=100001", r"`iterations` = 100001.*1\.\.100000"),
])
def test_integer_keys_are_bounded(text, match):
    with pytest.raises(ScenarioError, match=match):
        Scenario.paper().with_overrides(["control_rate=1000", text])


@pytest.mark.parametrize("key, whole", [("iterations", 2), ("screw_joint", 0)],
                         ids=["int", "optional_int"])
def test_a_fractional_integer_is_refused_with_a_hint(key, whole):
    with pytest.raises(ScenarioError, match=rf"`{key}` = 1\.5.*without a decimal point"):
        Scenario.paper().replace(**{key: 1.5})
    assert getattr(Scenario.paper().replace(**{key: whole}), key) == whole


def test_largest_encoder_is_accepted():
    s = Scenario.paper().replace(control_rate=1000.0, encoder_counts=2**31)
    assert s.encoder_counts == 2**31


def test_sweep_grid_values_are_checked_before_any_run(planar_dir):
    from pinilc.experiments.sweep.plan import parse_grid_arg, plan_sweep

    home, _ = planar_dir

    with pytest.raises(ScenarioError, match=r"grid 'encoder_counts=0,2147483649'.*"
                                            r"`encoder_counts` = 2147483649.*0\.\.2147483648"):
        parse_grid_arg("encoder_counts=0,2147483649")
    base = Scenario.paper().replace(control_rate=1000.0)
    with pytest.raises(ScenarioError, match=r"`encoder_counts` = 4294967296"):
        plan_sweep(base, {"encoder_counts": [0, 2**32]}, 1)
    with pytest.raises(InvalidParameterError, match=r"`seeds`.*9223372036854775807"):
        plan_sweep(base, {}, [1, 2**63])
    urdf = Scenario.paper().replace(robot=str(home / "arm.urdf"))
    with pytest.raises(ScenarioError, match=r"grid point coordinate='direct'.*`coordinate` = "
                                            r"'direct'.*no screw joint"):
        plan_sweep(urdf, {"coordinate": ["screw_angle", "direct"]}, 1)


# ----------------------------------------------------------------------------- the [plant] keys
def test_plant_keys_validate():
    assert (Scenario().plant, Scenario().mujoco_timestep, Scenario().mujoco_integrator) == \
        ("builtin", None, "implicitfast")
    with pytest.raises(ScenarioError, match=r"`plant` = 'MuJoCo'.*did you mean 'mujoco'"):
        Scenario(plant="MuJoCo")
    with pytest.raises(ScenarioError, match=r"`mujoco_timestep` = 0\.0.*> 0 \[s\].*or none"):
        Scenario(plant="mujoco", mujoco_timestep=0.0)
    with pytest.raises(ScenarioError, match=r"`mujoco_integrator` = 'rk4'.*did you mean 'RK4'"):
        Scenario(plant="mujoco", mujoco_integrator="rk4")
    s = Scenario.from_toml_string('[plant]\nplant = "mujoco"\nmujoco_timestep = 2.5e-5\n')
    assert (s.plant, s.mujoco_timestep) == ("mujoco", 2.5e-5)
    assert Scenario.from_toml_string(s.to_toml()) == s
    with pytest.raises(ScenarioError, match=r"key `plant` and the table \[plant\] share a name"):
        Scenario.from_toml_string('plant = "mujoco"\n[plant]\ncoordinate = "direct"\n')


def test_no_shipped_scenario_file_sets_a_key_outside_its_table():
    """Every key of every shipped scenario file (scenarios/*.toml, pinilc/data/*.toml) is in its
    own table: no key at top level and no law's key outside its [controller.<law>] table (the
    form paper.toml and Scenario.to_toml use); each file loads without a warning."""
    files = [(p, p) for p in sorted((REPO / "scenarios").glob("*.toml"))]
    files.append((shipped_scenario_path("paper"), "paper"))
    assert len(files) >= 9
    for path, source in files:
        misplaced = []

        def walk(table, keys, path=path, misplaced=misplaced):
            for k, v in keys.items():
                if isinstance(v, dict):
                    walk(f"{table}.{k}" if table else k, v)
                elif k not in SCENARIO_KEYS or SCENARIO_KEYS[k].table != table:
                    misplaced.append(f"{k} in [{table}]" if table else f"{k} at top level")

        walk("", tomllib.loads(path.read_text(encoding="utf-8")))
        assert not misplaced, f"{path.name}: {misplaced}"
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            load_scenario(source)


def test_control_delay_is_refused_beyond_the_trials_samples():
    """A computation delay of as many samples as a trial has, or more, would apply no command
    computed in the trial: refused by name with the delays allowed; one sample fewer runs."""
    base = Scenario.paper().replace(duration=0.05, dt=1e-3, output_rate=100.0, iterations=1,
                                    control_rate=100.0)  # 5 samples a trial
    assert base.replace(control_delay=4).control_delay == 4
    for delay in (5, 8):
        with pytest.raises(ScenarioError, match=rf"`control_delay` = {delay} is invalid; "
                           r"allowed: an integer in 0\.\.4 \[samples\]: fewer samples than a "
                           r"trial has \(5 at control_rate = 100\.0 Hz"):
            base.replace(control_delay=delay)
    with pytest.raises(ScenarioError, match=r"`control_delay` = 8 .*0\.\.4"):
        load_scenario("paper", ["duration=0.05", "dt=1e-3", "output_rate=100", "iterations=1",
                                "control_rate=100", "control_delay=8"])
