"""The notebooks in ``notebooks/`` run, are stored without outputs and hold no logic.

Every notebook is executed with nbclient (kernel ``python3``) in its quick mode
(``PINILC_NOTEBOOK_QUICK=1``, ``MPLBACKEND=Agg`` in the kernel's environment) on a temporary
copy, in a temporary working directory, so the stored notebooks stay output-free.

Time budget: each notebook must finish within ``NOTEBOOK_TIMEOUT`` (also nbclient's per-cell
timeout); all five together are meant to stay below ``TOTAL_BUDGET``. Measured on the 2-core
development machine: 01 6.4 s, 02 4.3 s, 03 16.6 s, 04 16.1 s, 05 8.5 s (52 s in total, about
4 s of each being the kernel's start and pinilc's import); 07 27 s and 09 27 s with the machine
loaded by other work (load average 4.8; 2026-12-21), most of it building the controllers and
starting the second process.
nbclient and ipykernel are in the ``notebooks`` extra (part of ``test``); without them the
execution test skips, except under ``CI=true`` where it fails.
"""

from __future__ import annotations

import os
import re
import shutil
import time
from pathlib import Path

import pytest

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
IDS = [p.stem for p in NOTEBOOKS]

#: Wall-time limit of one notebook, and nbclient's per-cell timeout [s].
NOTEBOOK_TIMEOUT = 300
#: Intended total for all notebooks in quick mode [s] (stated, checked per notebook above).
TOTAL_BUDGET = 180
#: The notebooks pinilc ships (a missing one is a failure, not a silently smaller suite).
EXPECTED = ("01_model_and_errata", "02_screw_nut_transmission", "03_reproduce_the_paper",
            "04_lambda_and_friction", "05_viewer", "06_your_robot", "07_your_loop",
            "08_unknown_plant", "09_two_process_loop")
#: Least number of inline figures each notebook draws (a figure that silently stops rendering,
#: e.g. a matplotlib Figure shown as text, fails the test).
MIN_FIGURES = {"01_model_and_errata": 1, "02_screw_nut_transmission": 3,
               "03_reproduce_the_paper": 14, "04_lambda_and_friction": 2, "06_your_robot": 2,
               "07_your_loop": 1, "08_unknown_plant": 1, "09_two_process_loop": 1}
#: A code line that defines a function or a class (logic belongs in the package).
DEFINITION = re.compile(r"^\s*(async\s+def|def|class)\s+\w")
QUICK_LINE = 'QUICK = os.environ.get("PINILC_NOTEBOOK_QUICK") == "1"'


def _nbformat():
    return pytest.importorskip("nbformat")


def _read(path: Path):
    return _nbformat().read(path, as_version=4)


def _code_cells(nb) -> list:
    return [c for c in nb.cells if c.cell_type == "code"]


def _require(module: str):
    try:
        return __import__(module)
    except ImportError:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI=true but `{module}` is not installed (pip install '.[notebooks]')")
        pytest.skip(f"`{module}` is not installed")


def test_every_expected_notebook_exists():
    assert set(EXPECTED) <= set(IDS), f"missing notebooks: {sorted(set(EXPECTED) - set(IDS))}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_notebook_is_stored_without_outputs(path):
    nb = _read(path)
    dirty = [i for i, c in enumerate(nb.cells) if c.cell_type == "code"
             and (c.get("outputs") or c.get("execution_count") is not None)]
    assert not dirty, (f"{path.name}: code cells {dirty} hold outputs or execution counts; clear "
                       "them (e.g. jupyter nbconvert --clear-output --inplace)")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_notebook_defines_no_functions_or_classes(path):
    nb = _read(path)
    found = [(i, line.strip()) for i, c in enumerate(nb.cells) if c.cell_type == "code"
             for line in c.source.splitlines() if DEFINITION.match(line)]
    assert not found, (f"{path.name}: code cells define functions or classes {found}; put the "
                       "logic in the package (e.g. pinilc.experiments.analysis) and call it")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_notebook_starts_with_quick_switch_and_explains(path):
    nb = _read(path)
    code = _code_cells(nb)
    assert code and QUICK_LINE in code[0].source, (
        f"{path.name}: the first code cell must set `{QUICK_LINE}`")
    assert nb.cells[0].cell_type == "markdown", f"{path.name}: must open with a markdown cell"
    n_md = sum(c.cell_type == "markdown" for c in nb.cells)
    assert n_md >= 3, f"{path.name}: only {n_md} markdown cells of explanation"


#: notebooks that use the source checkout's benchmarks/ (not part of the installed package): run
#: from the checkout's notebooks/ folder, as a user opens them, whatever pinilc's install
FROM_THE_CHECKOUT = {"09_two_process_loop.ipynb"}


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_notebook_executes(path, tmp_path, monkeypatch, record_property):
    nbformat = _nbformat()
    _require("ipykernel")
    nbclient = _require("nbclient")
    copy = tmp_path / path.name
    shutil.copyfile(path, copy)
    nb = nbformat.read(copy, as_version=4)
    work = tmp_path / "cwd"
    work.mkdir()
    if path.name in FROM_THE_CHECKOUT:
        work = path.parent  # where a user opens it: the checkout's notebooks/ folder
    # the kernel inherits this process's environment
    monkeypatch.setenv("PINILC_NOTEBOOK_QUICK", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("TMPDIR", str(tmp_path))  # files the notebooks write go to tmp_path
    client = nbclient.NotebookClient(nb, kernel_name="python3", timeout=NOTEBOOK_TIMEOUT,
                                     resources={"metadata": {"path": str(work)}})
    start = time.perf_counter()
    try:
        client.execute()
    except nbclient.exceptions.CellExecutionError as e:
        nbformat.write(nb, copy)
        pytest.fail(f"{path.name} failed (executed copy: {copy}):\n{e}")
    elapsed = time.perf_counter() - start
    nbformat.write(nb, copy)
    record_property("notebook_seconds", round(elapsed, 1))
    print(f"{path.name}: {elapsed:.1f} s")
    assert elapsed < NOTEBOOK_TIMEOUT, (
        f"{path.name} took {elapsed:.0f} s, more than its budget of {NOTEBOOK_TIMEOUT} s")
    errors = [o for c in _code_cells(nb) for o in c.outputs if o.get("output_type") == "error"]
    assert not errors, f"{path.name}: error outputs {errors}"
    images = sum("image/png" in o.get("data", {}) for c in _code_cells(nb) for o in c.outputs)
    assert images >= MIN_FIGURES.get(path.stem, 0), (
        f"{path.name}: {images} figures drawn inline, expected at least "
        f"{MIN_FIGURES.get(path.stem, 0)}")
    assert not any(c.get("outputs") for c in _code_cells(_read(path))), \
        f"{path.name}: executing the copy wrote outputs into the stored notebook"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_rendered_copy_with_outputs_is_in_step(path):
    """docs/notebooks/ holds each notebook executed in full mode (outputs and figures for a
    reader on a code host); its code must be the stored notebook's (regenerate with
    ``python notebooks/render.py``)."""
    rendered = path.parents[1] / "docs" / "notebooks" / path.name
    assert rendered.exists(), f"{rendered} is missing: run python notebooks/render.py"
    source, copy = _read(path), _read(rendered)
    src_code = [c["source"] for c in _code_cells(source)]
    copy_code = [c["source"] for c in _code_cells(copy)]
    assert copy_code == src_code, (f"{rendered.name} is stale (its code differs from "
                                   f"{path.name}): run python notebooks/render.py")
    assert sum(bool(c.get("outputs")) for c in _code_cells(copy)) >= 1, "no outputs"
    errors = [o for c in _code_cells(copy) for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors, f"{rendered.name} holds error outputs"
