"""pinilc.experiments.analysis: the screw grid, eq. (5) along q_d(t) and the sensitivity grid."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from pinilc.errors import InvalidParameterError, ShapeError
from pinilc.experiments import analysis
from pinilc.model import paper
from pinilc.model.parameters import ArmParameters
from pinilc.model.transmission import ScrewNut
from pinilc.sim.scenario import Scenario
from pinilc.sim.simulate import run_experiment
from pinilc.sim.trajectories.motion import PaperTrajectory

#: eq. (4) grid entries vs ScrewNut evaluated one by one (same arithmetic: rounding only)
RTOL_LAMBDA = 1e-14
#: eq. (5) corrected vs Pinocchio RNEA [relative to the largest torque]
RTOL_TORQUE = 1e-12
#: metrics of sensitivity_grid vs a direct run_experiment (same scenario: identical)
RTOL_METRIC = 1e-12


def _tiny(**changes) -> Scenario:
    """A 0.1 s, 2-iteration experiment at dt = 1 ms (tens of milliseconds to run)."""
    return Scenario.paper().replace(duration=0.1, dt=1e-3, iterations=2, output_rate=100.0,
                                    engine="pinocchio", **changes)


# --------------------------------------------------------------------------- transmission_grid
def test_transmission_grid_matches_screwnut_pointwise():
    rng = np.random.default_rng(3)
    fs = np.sort(rng.uniform(0.0, 0.4, 5))
    psis = np.sort(rng.uniform(1.0, 60.0, 4))
    screw = ScrewNut.paper("exact")
    grid = analysis.transmission_grid(fs, psis, screw)
    assert grid.lambda_up.shape == (5, 4) and grid.self_locking_friction.shape == (4,)
    for i, f in enumerate(fs):
        for j, psi in enumerate(psis):
            s = dataclasses.replace(screw, friction=float(f), thread_angle=float(psi))
            for name in ("lambda_up", "lambda_down", "lambda_down_printed", "efficiency_up",
                         "efficiency_down"):
                assert_allclose(getattr(grid, name)[i, j], getattr(s, name), rtol=RTOL_LAMBDA,
                                err_msg=f"{name} at f={f}, psi={psi}")
            assert grid.self_locking[i, j] == s.self_locking, f"self_locking at f={f}, psi={psi}"
    for j, psi in enumerate(psis):
        s = dataclasses.replace(screw, thread_angle=float(psi))
        assert_allclose(grid.self_locking_friction[j], s.self_locking_friction,
                        rtol=RTOL_LAMBDA, err_msg=f"f* at psi={psi}")


def test_transmission_grid_self_locking_boundary_and_paper_point():
    f_star = ScrewNut.paper().self_locking_friction
    grid = analysis.transmission_grid([0.0, 0.99 * f_star, 1.01 * f_star, 0.15], [15.0])
    assert_array_equal(grid.self_locking[:, 0], [False, False, True, True],
                       err_msg="self-locking must switch on at f* = tan(delta) cos(alpha_n)")
    assert_allclose(grid.lambda_up[3, 0], 0.20665, atol=5e-6,
                    err_msg="Lambda_u of the paper's screw (eq. (4))")
    assert_allclose(grid.lambda_down[3, 0], 0.10469, atol=5e-6,
                    err_msg="Lambda_d of the paper's screw (positive convention)")
    assert_allclose(grid.lambda_up[0, 0], ScrewNut.paper().tan_lead, rtol=1e-14,
                    err_msg="frictionless Lambda_u must be tan(delta)")


def test_transmission_grid_jamming_friction_is_nan():
    screw = ScrewNut.paper()
    jam = math.cos(screw.normal_flank_angle) / screw.tan_lead
    grid = analysis.transmission_grid([0.15, 1.01 * jam], [15.0])
    assert np.isfinite(grid.lambda_up[0, 0])
    assert np.isnan(grid.lambda_up[1, 0]) and np.isnan(grid.efficiency_down[1, 0])
    assert not grid.self_locking[1, 0]


@pytest.mark.parametrize(("frictions", "angles", "error", "match"), [
    ([0.2, 0.1], [15.0], ShapeError, "strictly increasing"),
    ([], [15.0], ShapeError, "non-empty"),
    ([[0.1, 0.2]], [15.0], ShapeError, "1-D"),
    ([-0.1, 0.1], [15.0], InvalidParameterError, "frictions"),
    ([0.1], [0.0, 15.0], InvalidParameterError, r"thread_angles.*> 0"),
    ([0.1], [15.0, 90.0], InvalidParameterError, r"thread_angles.*< 90"),
    ([0.1], ["x"], ShapeError, "thread_angles"),
], ids=["decreasing", "empty", "2-D", "negative-f", "psi-0", "psi-90", "not-a-number"])
def test_transmission_grid_rejects_bad_axes(frictions, angles, error, match):
    with pytest.raises(error, match=match):
        analysis.transmission_grid(frictions, angles)


def test_transmission_grid_rejects_non_screw():
    with pytest.raises(InvalidParameterError, match="screw"):
        analysis.transmission_grid([0.1], [15.0], screw="paper")


# --------------------------------------------------------------------------- eq. (5) along q_d
def test_eq5_corrected_equals_rnea_in_direct_coordinate():
    t = np.linspace(0.0, 4.0, 97)
    tau5 = analysis.eq5_along_trajectory(t, coordinate="direct")
    rnea = analysis.rnea_along_trajectory(t)
    assert tau5.shape == rnea.shape == (97, 3)
    assert_allclose(tau5, rnea, rtol=0, atol=RTOL_TORQUE * np.abs(rnea).max(),
                    err_msg="corrected eq. (5) vs Pinocchio RNEA along q_d(t)")


def test_eq5_printed_tau3_differs_by_the_e2_term():
    """Printed minus corrected tau3 = (1/2) m3 l1 l2 sin(q3) (q3'^2 - q2'^2) (erratum E2)."""
    p = ArmParameters.paper()
    t = np.linspace(0.0, 1.0, 41)
    printed = analysis.eq5_along_trajectory(t, paper.Errata.only("t_row_has_q1ddot",
                                                                  "m33_uses_l2"))
    fixed = analysis.eq5_along_trajectory(t)
    traj = PaperTrajectory()
    q, v = traj.position(t), traj.velocity(t)
    expected = 0.5 * p.m3 * p.l1 * p.l2 * np.sin(q[:, 2]) * (v[:, 2] ** 2 - v[:, 1] ** 2)
    assert_allclose(printed[:, 2] - fixed[:, 2], expected, atol=1e-12,
                    err_msg="tau3 printed - corrected vs the E2 term")
    assert_allclose(printed[:, :2], fixed[:, :2], rtol=0, atol=0,
                    err_msg="E2 must change tau3 only")


def test_eq5_along_trajectory_matches_eq8_in_screw_angle():
    t = np.linspace(0.1, 3.9, 23)
    traj = PaperTrajectory()
    p, s = ArmParameters.paper(), ScrewNut.paper()
    tau5 = analysis.eq5_along_trajectory(t)
    tau8 = np.array([paper.eq8_torques(traj.position(x), traj.velocity(x), traj.acceleration(x),
                                       p, s) for x in t])
    assert_allclose(tau5, tau8, rtol=1e-13, atol=1e-15,
                    err_msg="corrected eq. (5) vs eq. (8) along q_d(t) (screw_angle)")


@pytest.mark.parametrize("t", [np.zeros((2, 2)), [0.0, np.nan], "abc"], ids=["2-D", "nan", "str"])
def test_trajectory_functions_reject_bad_times(t):
    with pytest.raises(ShapeError, match="`t`"):
        analysis.eq5_along_trajectory(t)
    with pytest.raises(ShapeError, match="`t`"):
        analysis.rnea_along_trajectory(t)


# --------------------------------------------------------------------------- sensitivity_grid
def test_sensitivity_grid_agrees_with_single_runs():
    base = _tiny()
    grid = analysis.sensitivity_grid(base, [0.05, 0.2], [5.0, 30.0])
    assert grid.final_max_abs_e.shape == (2, 2, 3) and grid.status.shape == (2, 2)
    assert_array_equal(grid.status, [["ok", "ok"], ["ok", "ok"]])
    assert grid.coordinate == "screw_angle" and grid.iterations == 2
    exp = run_experiment(base.replace(friction=0.2, thread_angle=5.0))
    assert_allclose(grid.final_max_abs_e[1, 0], exp.final_max_abs_e, rtol=RTOL_METRIC,
                    err_msg="grid point (f=0.2, psi=5) vs run_experiment")
    assert_allclose(grid.final_max_abs_edot[1, 0], exp.trials[-1].max_abs_edot,
                    rtol=RTOL_METRIC, err_msg="max|e'| at (f=0.2, psi=5) vs run_experiment")
    s = ScrewNut(0.005, 0.016, 30.0, 0.05)
    assert_allclose([grid.lambda_up[0, 1], grid.lambda_down[0, 1]],
                    [s.lambda_up, s.lambda_down], rtol=RTOL_LAMBDA,
                    err_msg="Lambdas of the grid point (f=0.05, psi=30)")


def test_sensitivity_grid_screw_matters_only_through_the_transmission():
    screw_grid = analysis.sensitivity_grid(_tiny(), [0.05, 0.15, 0.25], [15.0])
    assert screw_grid.monotone("friction").all(), "screw_angle: error must grow with friction"
    assert screw_grid.final_max_abs_e[0, 0, 0] < screw_grid.final_max_abs_e[-1, 0, 0]
    direct = analysis.sensitivity_grid(_tiny(coordinate="direct"), [0.05, 0.25], [5.0, 30.0])
    e = direct.final_max_abs_e
    assert_allclose(e, np.broadcast_to(e[0, 0], e.shape), rtol=0, atol=0,
                    err_msg="in 'direct' the screw is bypassed: f and psi must not act")
    assert math.isnan(direct.rank_correlation())


def test_sensitivity_grid_rejects_bad_input():
    with pytest.raises(InvalidParameterError, match="lambda_up"):
        analysis.sensitivity_grid(_tiny(lambda_up=0.3, lambda_down=0.1), [0.1], [15.0])
    with pytest.raises(InvalidParameterError, match="Scenario"):
        analysis.sensitivity_grid("paper", [0.1], [15.0])
    with pytest.raises(InvalidParameterError, match="engine"):
        analysis.sensitivity_grid(_tiny(), [0.1], [15.0], engine="matlab")
    with pytest.raises(ShapeError, match="frictions"):
        analysis.sensitivity_grid(_tiny(), [0.2, 0.1], [15.0])


def _grid(values, lam=None) -> analysis.SensitivityGrid:
    values = np.asarray(values, dtype=float)
    e = np.zeros(values.shape + (3,))
    e[..., 0] = values
    lam = np.arange(values.size, dtype=float).reshape(values.shape) if lam is None else lam
    return analysis.SensitivityGrid(
        frictions=np.arange(values.shape[0], dtype=float), thread_angles=np.arange(
            values.shape[1], dtype=float) + 1.0, coordinate="screw_angle", lambda_up=lam,
        lambda_down=lam, final_max_abs_e=e, final_max_abs_edot=e, status=np.full(
            values.shape, "ok"), iterations=1, wall_time=0.0)


def test_monotone_and_rank_correlation_on_known_values():
    g = _grid([[1.0, 2.0, 9.0],
               [3.0, 1.5, 9.0],
               [4.0, 5.0, np.nan]])
    assert_array_equal(g.monotone("friction"), [True, False, False],
                       err_msg="per thread angle: increasing, dip, NaN")
    assert_array_equal(g.monotone("thread_angle"), [True, False, False],
                       err_msg="per friction: increasing, dip, NaN")
    increasing = _grid([[1.0, 2.0], [3.0, 4.0]])
    assert increasing.rank_correlation() == pytest.approx(1.0)
    decreasing = _grid([[4.0, 3.0], [2.0, 1.0]])
    assert decreasing.rank_correlation() == pytest.approx(-1.0)
    assert math.isnan(_grid([[1.0, 1.0], [1.0, 1.0]]).rank_correlation())
    with pytest.raises(InvalidParameterError, match="axis"):
        g.monotone("pitch")
    with pytest.raises(InvalidParameterError, match="joint"):
        g.monotone("friction", joint=4)
    with pytest.raises(InvalidParameterError, match="metric"):
        g.rank_correlation(metric="rms_e")
