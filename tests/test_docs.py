"""The documentation that is generated from the code stays in step with it."""

from pathlib import Path

import pytest

from pinilc.sim.scenario import describe_keys

ROOT = Path(__file__).resolve().parents[1]


def test_scenario_key_table_is_current():
    text = (ROOT / "docs" / "scenario.md").read_text(encoding="utf-8")
    assert describe_keys().strip() in text, (
        "docs/scenario.md is stale; regenerate the table with "
        "python -c 'from pinilc.sim.scenario import describe_keys; print(describe_keys())'")


def test_architecture_names_every_module():
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    src = ROOT / "src" / "pinilc"
    missing = [p.relative_to(src).as_posix() for p in src.rglob("*.py")
               if p.name != "__init__.py" and p.relative_to(src).as_posix() not in text]
    assert not missing, f"docs/architecture.md does not mention: {missing}"


def test_the_unreleased_flat_import_paths_are_gone():
    """pinilc 0.1 was never released with flat module paths (``pinilc.simulate``, ...): they
    do not import, and no module exists twice under two names."""
    import importlib

    for old in ("pinilc.simulate", "pinilc.scenario", "pinilc.engines", "pinilc.controllers",
                "pinilc.viz", "pinilc.step"):
        with pytest.raises(ModuleNotFoundError):
            importlib.import_module(old)


def _import_graph():
    """Module -> the pinilc modules it imports, at module level or inside functions (AST)."""
    import ast

    src = ROOT / "src"
    mods = {}
    for p in (src / "pinilc").rglob("*.py"):
        parts = list(p.relative_to(src).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = p

    def resolve(name):
        while name and name not in mods:
            name = name.rsplit(".", 1)[0] if "." in name else ""
        return name

    graph = {m: set() for m in mods}
    for m, p in mods.items():
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            targets = []
            is_from = isinstance(node, ast.ImportFrom) and node.module
            if is_from and node.module.startswith("pinilc"):
                targets = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in mods
                           else resolve(node.module) for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [resolve(a.name) for a in node.names if a.name.startswith("pinilc")]
            graph[m].update(t for t in targets if t and t != m)
    return graph


def test_no_import_cycle_even_through_function_level_imports():
    graph = _import_graph()
    index, low, stack, on, cycles = {}, {}, [], set(), []

    def strong(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in list(graph):
        if v not in index:
            strong(v)
    assert not cycles, f"import cycles: {cycles}"


def test_guarantees_name_tests_that_exist():
    import re

    text = (ROOT / "docs" / "guarantees.md").read_text(encoding="utf-8")
    named = re.findall(r"`(test_\w+\.py)::(\w+)`", text)
    assert len(named) >= 20, "docs/guarantees.md names its tests as `file::test`"
    missing = [f"{f}::{t}" for f, t in named
               if f"def {t}(" not in (ROOT / "tests" / f).read_text(encoding="utf-8")]
    assert not missing, f"docs/guarantees.md names tests that do not exist: {missing}"
