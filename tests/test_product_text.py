"""The repository's text speaks of the package, not of how it was made.

Every text file git knows of (tracked, or new and not ignored: ``*.md``, ``*.py``, ``*.toml``,
``*.txt``, ``*.cfg`` and the cells' sources of ``*.ipynb``) is free of work-history words: no
numbered sessions, tracker issues, rounds or stops. CHANGELOG.md, where the history belongs, and
this file, which names the words, are exempt. The README keeps the two commands CI and users
rely on, and the relative links of the documentation resolve.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path
from urllib.parse import unquote

import pytest

ROOT = Path(__file__).resolve().parents[1]
SUFFIXES = (".md", ".py", ".toml", ".txt", ".cfg", ".ipynb")
EXEMPT = {"CHANGELOG.md", "tests/test_product_text.py"}
HISTORY = re.compile("|".join(f"(?:{p})" for p in (
    r"\bsession [0-9]+\b",
    r"\bsessions? [0-9]",
    r"\bissue ?#?[0-9]+\b",
    r"\bround [0-9]+\b",
    r"\b(this|last|next|previous) (round|session)\b",
    r"\bstop [0-9]+\b",
)), re.IGNORECASE)
#: the README's two commands, verbatim (``.ci/run`` runs the second one as it is written)
MAIN_JOB = "pip install . && pinilc reproduce --out reproduction"
TEST_JOB = 'pip install ".[test]" && python -m pytest'


def _git_files() -> list[str]:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    out = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
                         cwd=ROOT, capture_output=True, text=True, timeout=60, check=True)
    return sorted({f for f in out.stdout.split("\0") if f})


def _lines(path: Path) -> list[str]:
    text = path.read_text(encoding="utf-8", errors="replace")
    if path.suffix != ".ipynb":
        return text.splitlines()
    cells = json.loads(text).get("cells", [])
    return [line for cell in cells for line in "".join(cell.get("source", [])).splitlines()]


def _text_files() -> list[str]:
    return [f for f in _git_files()
            if f.endswith(SUFFIXES) and f not in EXEMPT and (ROOT / f).is_file()]


def test_the_pattern_finds_history_words():
    # the words are joined here, so that this file itself holds no history word to a grep
    sess, iss = "sess" + "ion", "iss" + "ue"
    for text in (f"as measured in {sess} 6", f"{sess}s 4-5", f"{iss} 21's numbers",
                 f"({iss} #13)", f"{iss.title()}17 item 5", "round 3", "this round's measurement",
                 f"the last {sess}", "stop 2"):
        assert HISTORY.search(text), text
    for text in ("a round trip", "rounding", "start_new_session=True", "the issue's",
                 "a branch of the step", "the helper function", "stopped"):
        assert not HISTORY.search(text), text


def test_no_history_words_in_the_repository_text():
    hits = [f"{f}:{i}: {line.strip()[:120]}"
            for f in _text_files()
            for i, line in enumerate(_lines(ROOT / f), 1) if HISTORY.search(line)]
    assert not hits, ("text that names how the package was made (say what the package does, "
                      "date a measurement instead):\n" + "\n".join(hits))


def test_readme_keeps_the_two_commands_and_ci_runs_the_second():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    for command in (MAIN_JOB, TEST_JOB):
        assert f"```bash\n{command}\n```" in readme, f"the README lost {command!r}"
    assert TEST_JOB in (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert len(readme.splitlines()) <= 130, "the README is a front page: details go to docs/"


LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


@pytest.mark.parametrize("name", ["README.md", "CHANGELOG.md"]
                         + sorted(p.relative_to(ROOT).as_posix()
                                  for p in (ROOT / "docs").glob("*.md")))
def test_relative_links_resolve(name):
    path = ROOT / name
    broken = []
    for target in LINK.findall(path.read_text(encoding="utf-8")):
        if re.match(r"[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue  # a URL or an anchor in the same page
        file = unquote(target.split("#", 1)[0])
        if not (path.parent / file).exists():
            broken.append(target)
    assert not broken, f"{name} links to files that do not exist: {broken}"
