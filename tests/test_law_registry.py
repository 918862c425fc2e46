"""The law registry and its declarations: what a law declares in its own module (its settings,
its law-record fields) and how the registry, the record, the scenario tables and the import
layers follow from it."""

from __future__ import annotations

import ast
import dataclasses
import importlib.metadata
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import pinilc
from pinilc.control import BUILT_IN, CONTROLLERS, arimoto_ilc, base, build_registry, p_ilc
from pinilc.errors import InvalidParameterError, ModelError, ScenarioError
from pinilc.sim.scenario import SCENARIO_KEYS, TABLES, Scenario, load_scenario

SRC = Path(pinilc.__file__).parent
ABOVE = ("pinilc.sim", "pinilc.experiments", "pinilc.output")


def _imports_above(folder: str) -> list[str]:
    """``file:line module`` of every import (at any depth) of a layer above ``folder``."""
    out = []
    for path in sorted((SRC / folder).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            for name in names:
                if any(name == top or name.startswith(top + ".") for top in ABOVE):
                    out.append(f"{path.relative_to(SRC)}:{node.lineno} {name}")
                    break
    return out


def test_control_imports_nothing_of_the_layers_above():
    """No module of control/ imports pinilc.sim, pinilc.experiments or pinilc.output, not
    even inside a function: a law gets what it needs through its parameters."""
    assert _imports_above("control") == []


def test_model_imports_nothing_of_the_layers_above():
    assert _imports_above("model") == []


def test_settings_and_the_laws_import_without_the_simulator():
    """The KeySpec machinery and the laws (with their declared settings) load without any
    module of pinilc.sim."""
    code = ("import sys, pinilc.settings, pinilc.control; "
            "print(sorted(m for m in sys.modules if m.startswith('pinilc.sim')))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={"PYTHONPATH": str(SRC.parent), "PATH": "/usr/bin:/bin"},
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


# ------------------------------------------------------------------------------ registry
def _point(name, value):
    return importlib.metadata.EntryPoint(name, value, "pinilc.laws")


def test_an_entry_point_clashing_with_a_registered_name_is_refused():
    with pytest.raises(InvalidParameterError, match="not registered yet"):
        build_registry(BUILT_IN, [_point("pd", "pinilc.control.pd:PD")])


def test_an_entry_point_that_is_no_controller_is_refused():
    with pytest.raises(InvalidParameterError, match="a subclass of pinilc.control.Controller"):
        build_registry(BUILT_IN, [_point("err", "pinilc.errors:PinilcError")])
    with pytest.raises(InvalidParameterError, match="a 'module:Class' that loads"):
        build_registry(BUILT_IN, [_point("none", "pinilc.no_such_module:Law")])


def test_two_declarations_of_one_record_field_must_agree():
    class Wider(p_ilc.PILC):
        name = "wider"

        @classmethod
        def record_fields(cls, fields, n, w, c):
            super().record_fields(fields, n, w, c)
            fields.add("L", "f8", (2 * n,), (2 * w,))  # arimoto_ilc's L is (n,) of (w,)

    with pytest.raises(ModelError, match="'L'"):
        build_registry(BUILT_IN + (Wider,), [])
    for kind, cls in enumerate(CONTROLLERS.values()):
        assert cls.kind == kind


def test_the_record_is_the_header_and_the_declared_fields():
    dtype = base.law_params_dtype(3)
    assert dtype.names[:6] == ("kind", "n", "p", "tj", "nscale", "nradius")
    own = set()
    for cls in CONTROLLERS.values():
        fields = base.Fields()
        cls.record_fields(fields, 3, 8, 30)
        own |= {item[0] for item in fields.items}
    assert set(dtype.names) == own | set(dtype.names[:6])


def test_the_feed_forward_ilc_laws_share_one_law():
    assert p_ilc.law is base.feedforward_law
    assert arimoto_ilc.law is base.feedforward_law


def test_servo_bandwidth_sets_the_gains_of_a_law_that_declares_them():
    from pinilc.sim.kernel.servo import apply_gains
    from pinilc.sim.plants.build import build_plant

    sc = Scenario.paper().replace(servo_bandwidth=[20.0, 20.0, 20.0], control_rate=2000.0,
                                  servo_law="implicit")
    nominal = build_plant(sc)

    class NoGains(p_ilc.PILC):
        pd_gains = False

    with_gains = p_ilc.PILC([1.0] * 3, [1.0] * 3, [0.0] * 3)
    without = NoGains([1.0] * 3, [1.0] * 3, [0.0] * 3)
    apply_gains(with_gains, sc, nominal)
    apply_gains(without, sc, nominal)
    assert not np.allclose(with_gains.kp, 1.0)
    assert list(without.kp) == [1.0] * 3


# ------------------------------------------------------------------------------ law tables
def test_a_laws_own_keys_are_in_its_table():
    assert SCENARIO_KEYS["ilc_learning_gain"].table == "controller.arimoto_ilc"
    assert SCENARIO_KEYS["regressor_rate"].table == "controller.regressor_ilc"
    assert SCENARIO_KEYS["ilc_position_gain"].table == "controller"  # two laws share it
    assert {"controller.arimoto_ilc", "controller.regressor_ilc"} <= set(TABLES)


def test_a_flat_law_key_in_controller_loads_with_a_deprecation_naming_its_table(tmp_path):
    old = tmp_path / "old.toml"
    old.write_text('[experiment]\ncontroller = "arimoto_ilc"\n\n'
                   '[controller]\nilc_learning_gain = [5.0, 5.0, 5.0]\n')
    with pytest.warns(DeprecationWarning, match=r"ilc_learning_gain.*\[controller\.arimoto_ilc\]"):
        s = load_scenario(old)
    assert s == Scenario.paper().replace(controller="arimoto_ilc", ilc_learning_gain=[5.0] * 3)
    new = tmp_path / "new.toml"
    new.write_text(s.to_toml())
    assert "[controller.arimoto_ilc]\nilc_learning_gain = [5.0, 5.0, 5.0]" in s.to_toml()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_scenario(new) == s
    with pytest.warns(DeprecationWarning, match="controller.arimoto_ilc"):
        assert Scenario.paper().with_overrides("controller.ilc_learning_gain=5") == \
            Scenario.paper().replace(ilc_learning_gain=[5.0])
    assert Scenario.paper().with_overrides(["controller=arimoto_ilc",
                                            "controller.arimoto_ilc.ilc_learning_gain=5"]) == \
        Scenario.paper().replace(controller="arimoto_ilc", ilc_learning_gain=[5.0])


def test_a_key_in_the_table_of_another_law_is_refused_unless_at_its_default():
    text = '[controller.arimoto_ilc]\nilc_learning_gain = {}\n'
    with pytest.raises(ScenarioError, match=r"unless controller = 'arimoto_ilc'"):
        Scenario.from_toml_string(text.format("[5.0, 5.0, 5.0]"))
    assert Scenario.from_toml_string(text.format("[10.0, 10.0, 10.0]")) == Scenario.paper()
    assert Scenario.from_toml_string('[experiment]\ncontroller = "arimoto_ilc"\n'
                                     + text.format("[5.0]")).ilc_learning_gain == (5.0,)
    with pytest.raises(ScenarioError, match=r"\[controller\.arimoto_ilc\]"):
        Scenario.from_toml_string("[controller.pd]\nkp = 1.0\n")


@pytest.mark.parametrize("controller", ["adaptive_ilc", "arimoto_ilc"])
def test_a_law_table_key_of_another_law_is_refused_alike_in_a_file_and_in_an_override(
        tmp_path, controller):
    """``--set controller.regressor_ilc.regressor_rate=...`` is the file's
    ``[controller.regressor_ilc]`` table: both are refused for another controller, naming the
    law's table and the keys the controller's own law table takes; both are taken for the
    law's own controller, and the flat key (no table) is taken for any."""
    law = tmp_path / "law.toml"
    law.write_text(f'[experiment]\ncontroller = "{controller}"\n\n'
                   "[controller.regressor_ilc]\nregressor_rate = 500.0\n")
    own = ("its own keys are those of [controller.arimoto_ilc]: ilc_learning_gain"
           if controller == "arimoto_ilc" else "it has no law table")
    allowed = (r"none \(its default\) in \[controller\.regressor_ilc\] unless controller = "
               rf"'regressor_ilc' \(.*controller '{controller}' does not read it; "
               + re.escape(own) + r"\)$")
    with pytest.raises(ScenarioError, match=allowed):
        load_scenario(law)
    override = "controller.regressor_ilc.regressor_rate=500"
    base = Scenario.paper().replace(controller=controller)
    for build in (lambda: base.with_overrides(override),
                  lambda: load_scenario("paper", [f"controller={controller}", override])):
        with pytest.raises(ScenarioError, match=allowed):
            build()
    from pinilc import cli

    assert cli.main(["simulate", "paper", "--set", f"controller={controller}", "--set",
                     override, "--out", str(tmp_path / "run")]) == 2
    assert not (tmp_path / "run").exists()
    assert load_scenario(law, ["controller=regressor_ilc"]).regressor_rate == 500.0
    assert Scenario.paper().with_overrides(["controller=regressor_ilc", override]) == \
        Scenario.paper().replace(controller="regressor_ilc", regressor_rate=500.0)
    assert base.with_overrides("regressor_rate=500").regressor_rate == 500.0
    # the last override of a key decides: a flat one after the table-qualified one is taken
    assert base.with_overrides([override, "regressor_rate=400"]).regressor_rate == 400.0


def test_to_toml_round_trips_a_setting_of_another_law():
    """A flat key of another law than the controller's (as an older file may set) is written
    before the tables, where the law table's rule does not refuse it."""
    s = Scenario.paper().replace(regressor_rate=20.0)
    text = s.to_toml()
    assert text.index("regressor_rate = 20.0") < text.index("[experiment]")
    assert Scenario.from_toml_string(text) == s


def test_every_law_table_is_a_dataclass_the_scenario_inherits():
    fields = {f.name for f in dataclasses.fields(Scenario)}
    assert {"ilc_learning_gain", "regressor_rate"} <= fields
    assert Scenario.paper().ilc_learning_gain == (10.0, 10.0, 10.0)


def test_the_engine_key_covers_the_dispatch_and_every_registered_law(monkeypatch):
    """The cache key hashes the generated dispatch and the module of every registered law, so
    a law added from another package (a file outside the driver's imports) rebuilds."""
    from pinilc.control import laws
    from pinilc.sim.engines import codegen, sources

    texts = sources.law_sources()
    assert texts["pinilc.control.laws:SOURCE"] == laws.SOURCE
    assert {cls.law_module or cls.__module__ for cls in CONTROLLERS.values()} <= set(texts)
    text = "ENGINE = 'compiled'\n"
    key = codegen.engine_key(text)
    foreign = dict(texts, mylaw_forgetting="def commit():\n    return 1\n")
    monkeypatch.setattr(sources, "law_sources", lambda: foreign)
    assert codegen.engine_key(text) != key


def test_the_regressor_ilc_takes_the_scenarios_motion_and_needs_one():
    """control/ holds no import of sim/: RegressorILC gets the desired motion from its caller
    (from_scenario: the scenario's), and refuses to be made without one."""
    from pinilc.control.regressor_ilc import RegressorILC
    from pinilc.errors import InvalidParameterError
    from pinilc.sim.plants.build import build_plant
    from pinilc.sim.scenario import Scenario

    sc = Scenario.paper().replace(controller="regressor_ilc", duration=0.5, iterations=1)
    plant = build_plant(sc)
    ctrl = RegressorILC.from_scenario(sc, plant)
    t = np.linspace(0.0, 0.5, 501)
    for name in ("position", "velocity", "acceleration"):
        np.testing.assert_array_equal(getattr(ctrl.trajectory, name)(t),
                                      getattr(sc.desired_motion(plant), name)(t))
    with pytest.raises(InvalidParameterError, match="trajectory"):
        RegressorILC(sc.kp, sc.kd, 0.0, 1e-6, plant, sc.dt, sc.duration)
