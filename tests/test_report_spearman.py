"""reproduce.spearman (the report's rank correlation): Spearman's rho with average ranks for
ties (scipy.stats.spearmanr)."""

from __future__ import annotations

import numpy as np
import pytest

from pinilc.experiments.reproduce import spearman as _spearman

RHO_ATOL = 1e-14


def test_ties_get_average_ranks():
    x, y = [0.1, 0.2, 0.2, 0.3, 0.5], [1.0, 3.0, 2.0, 4.0, 4.0]
    rx = np.array([1, 2.5, 2.5, 4, 5])  # by hand
    ry = np.array([1, 3, 2, 4.5, 4.5])
    expected = np.corrcoef(rx, ry)[0, 1]
    assert _spearman(x, y) == pytest.approx(expected, abs=RHO_ATOL)
    # ranking ties by their order (a plain argsort ranking) gives another number
    by_order = np.corrcoef(np.argsort(np.argsort(x)), np.argsort(np.argsort(y)))[0, 1]
    assert abs(by_order - expected) > 1e-3


def test_monotone_and_constant():
    x = np.linspace(0.0, 1.0, 7)
    assert _spearman(x, np.exp(x)) == pytest.approx(1.0, abs=RHO_ATOL)
    assert _spearman(x, -(x**3)) == pytest.approx(-1.0, abs=RHO_ATOL)
    assert np.isnan(_spearman(x, np.ones_like(x)))
    assert np.isnan(_spearman(np.ones(3), [1.0, 2.0, 3.0]))
