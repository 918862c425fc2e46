"""pinilc.markdown: the one set of table and number helpers of the reports."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pinilc.markdown import MISSING, cell, fmt, table, verdict


@pytest.mark.parametrize("x, digits, expected", [
    (0.000123456, 3, "0.000123"), (123456.0, 3, "1.23e+05"), (2.0, 3, "2"),
    (np.float64(0.5), 2, "0.5"), (7, 3, "7"), (math.nan, 3, MISSING), (math.inf, 3, MISSING),
    (None, 3, MISSING), ("text", 3, "text")],
    ids=["small", "large", "integer-valued", "numpy", "int", "nan", "inf", "none", "string"])
def test_fmt(x, digits, expected):
    assert fmt(x, digits) == expected


def test_cell_escapes_pipes():
    assert cell("a | b") == "a \\| b"
    assert cell(3) == "3"


def test_table_escapes_every_pipe_and_has_one_separator():
    text = table(["run | law", "x"], [["screw | eq. (7)", 1], ["direct | pd", 2]])
    lines = text.splitlines()
    assert lines[0] == "| run \\| law | x |"
    assert lines[1] == "|---|---|"
    assert lines[2] == "| screw \\| eq. (7) | 1 |"
    assert len(lines) == 4
    # every row has as many unescaped separators as the header
    bars = [len(line.replace("\\|", "").split("|")) for line in lines]
    assert len(set(bars)) == 1, bars


def test_verdict():
    assert verdict(True) == "**holds**"
    assert verdict(False) == "**does not hold**"
