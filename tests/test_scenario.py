"""Tests of pinilc.sim.scenario: loading, flattening, overrides, validation, round trips."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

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


def test_scenarios_dir_copy_is_identical_to_package_data():
    shipped = shipped_scenario_path("paper").read_bytes()
    assert (REPO / "scenarios" / "paper.toml").read_bytes() == shipped
    assert Scenario.from_toml(REPO / "scenarios" / "paper.toml") == Scenario.paper()


def test_paper_file_sets_every_key_in_its_table():
    data = tomllib.loads(shipped_scenario_path("paper").read_text())
    assert set(data) == set(TABLES), "paper.toml should use exactly the documented tables"
    seen = {k: t for t, keys in data.items() for k in keys}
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
    ("seed=-1", r"`seed` = -1.*>= 0"),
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
def test_file_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[screw]\nfriction = 'high'\n")
    with pytest.raises(ScenarioError, match=rf"{bad}: `friction` = 'high'.*number"):
        Scenario.from_toml(bad)
    bad.write_text("[arm]\nfriction = 0.1\n")
    with pytest.raises(ScenarioError, match=r"bad\.toml: `friction`.*\[screw\].*not in \[arm\]"):
        Scenario.from_toml(bad)
    bad.write_text("friction = 0.1\n[screw]\nfriction = 0.2\n")
    with pytest.raises(ScenarioError, match=r"bad\.toml: `friction`.*given once"):
        Scenario.from_toml(bad)
    bad.write_text("[scrw]\nfriction = 0.2\n")
    with pytest.raises(ScenarioError, match=r"bad\.toml: `\[scrw\]`.*did you mean 'screw'"):
        Scenario.from_toml(bad)
    bad.write_text("[screw]\nfricton = 0.2\n")
    with pytest.raises(ScenarioError, match=r"`fricton`.*in table \[screw\].*did you mean"):
        Scenario.from_toml(bad)
    bad.write_text("friction = \n")
    with pytest.raises(ScenarioError, match=r"`path` = .*bad\.toml.*valid TOML"):
        Scenario.from_toml(bad)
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
