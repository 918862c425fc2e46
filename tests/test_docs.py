"""The documentation that is generated from the code stays in step with it."""

from pathlib import Path

from pinilc.scenario import describe_keys

ROOT = Path(__file__).resolve().parents[1]


def test_scenario_key_table_is_current():
    text = (ROOT / "docs" / "scenario.md").read_text(encoding="utf-8")
    assert describe_keys().strip() in text, (
        "docs/scenario.md is stale; regenerate the table with "
        "python -c 'from pinilc.scenario import describe_keys; print(describe_keys())'")


def test_architecture_names_every_module():
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    src = ROOT / "src" / "pinilc"
    missing = [p.relative_to(src).as_posix() for p in src.rglob("*.py")
               if p.name != "__init__.py" and p.relative_to(src).as_posix() not in text]
    assert not missing, f"docs/architecture.md does not mention: {missing}"
