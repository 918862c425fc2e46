"""Any URDF arm: Robot, robots by name, polarised C regressor, trajectories, runs."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from planar_arm import C1, C2, I1, I2, L1, M1, M2, planar_urdf

from pinilc.errors import InvalidParameterError, ModelError, ScenarioError
from pinilc.model.plant import Plant
from pinilc.model.regressor import robot_base_parameters
from pinilc.model.robot import Robot
from pinilc.model.robots import ROBOTS, available_robots, load_robot
from pinilc.sim.scenario import Scenario
from pinilc.sim.simulate import build_plant, run_experiment
from pinilc.sim.trajectories.motion import (
    FileTrajectory,
    SineTrajectory,
    check_limits,
    trajectory_of,
)


def write(tmp_path, text, name="arm.urdf"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def closed_form(q, v, g=9.81):
    """M, C, G of the planar 2-link arm (Spong's textbook form, gravity along -y)."""
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    m11 = I1 + I2 + M1 * C1**2 + M2 * (L1**2 + C2**2 + 2 * L1 * C2 * c2)
    m12 = I2 + M2 * (C2**2 + L1 * C2 * c2)
    m22 = I2 + M2 * C2**2
    h = -M2 * L1 * C2 * s2
    C = np.array([[h * v[1], h * (v[0] + v[1])], [-h * v[0], 0.0]])
    G = np.array([(M1 * C1 + M2 * L1) * g * math.cos(q[0]) + M2 * C2 * g * math.cos(q[0] + q[1]),
                  M2 * C2 * g * math.cos(q[0] + q[1])])
    return np.array([[m11, m12], [m12, m22]]), C, G


@pytest.fixture()
def planar(tmp_path):
    robot = Robot.from_urdf(write(tmp_path, planar_urdf()), g=0.0)
    robot.model.gravity.linear = np.array([0.0, -9.81, 0.0])
    return robot


def test_planar_two_link_matches_closed_form(planar):
    rng = np.random.default_rng(0)
    for _ in range(50):
        q, v = rng.uniform(-3, 3, 2), rng.normal(size=2)
        M, C, G = closed_form(q, v)
        assert np.allclose(planar.mass_matrix(q), M, atol=1e-12)
        assert np.allclose(planar.coriolis_matrix(q, v) @ v, C @ v, atol=1e-12)
        assert np.allclose(planar.gravity(q), G, atol=1e-12)
        # Christoffel C is unique given M: compare the matrices, not only C v
        assert np.allclose(planar.coriolis_matrix(q, v), C, atol=1e-12)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_polarised_coriolis_regressor_matches_pinocchio(name):
    robot = load_robot(name)
    rng = np.random.default_rng(1)
    pi = robot.inertial_parameters()
    lo, hi = robot.lower, robot.upper
    worst = 0.0
    for _ in range(100):
        q = rng.uniform(lo, hi)
        v, w = rng.normal(size=robot.n), rng.normal(size=robot.n)
        ref = robot.coriolis_matrix(q, v) @ w + robot.gravity(q)
        got = robot.coriolis_regressor(q, v, w) @ pi
        worst = max(worst, float(np.max(np.abs(got - ref))) / max(1.0, np.max(np.abs(ref))))
    assert worst < 1e-10


def test_continuous_joints_coordinates_and_dynamics(tmp_path):
    robot = Robot.from_urdf(write(tmp_path, planar_urdf("continuous")))
    assert robot.nq == 3 and robot.n == 2
    assert robot.joint_kinds == ("revolute", "continuous")
    theta = np.array([0.3, 2.9])
    x = robot.configuration(theta)
    assert np.allclose(x, [0.3, math.cos(2.9), math.sin(2.9)])
    assert np.allclose(robot.coordinates(x), theta)
    ref = Robot.from_urdf(write(tmp_path, planar_urdf(), "rev.urdf"))
    for th in ([0.3, 2.9], [-1.0, -3.1]):
        assert np.allclose(robot.mass_matrix(th), ref.mass_matrix(th), atol=1e-13)
        assert np.allclose(robot.gravity(th), ref.gravity(th), atol=1e-13)


def test_continuous_joints_end_to_end(tmp_path):
    path = write(tmp_path, planar_urdf("continuous"))
    s = Scenario.paper().replace(robot=str(path), controller="pd_plus", iterations=2,
                                 duration=1.0, dt=1e-3, disturbance_amplitude=0.0,
                                 trajectory_amplitude=(0.5, 2.0))
    exp = run_experiment(s)
    assert exp.engine == "pinocchio" and exp.status == "ok"
    # the continuous joint swings through +-pi without a jump in its coordinate
    q2 = exp.trials[-1].q[:, 1]
    assert np.max(np.abs(np.diff(q2))) < 0.1
    assert exp.trials[-1].max_abs_e[1] < 0.05


def test_locked_fingers_reduce_the_panda():
    panda = load_robot("panda")
    assert panda.n == 7 and set(panda.locked) == {"panda_finger_joint1", "panda_finger_joint2"}
    # the reduced model's mass matrix is the full one's arm block at the locked fingers
    path = available_robots()["panda"]
    model = pin.buildModelFromUrdf(str(path))
    q = pin.neutral(model)
    q[:7] = panda.reference_coordinates()
    M = pin.crba(model, model.createData(), q)
    M = np.triu(M) + np.triu(M, 1).T
    assert np.allclose(panda.mass_matrix(panda.reference_coordinates()), M[:7, :7], atol=1e-12)


def test_mimic_joint_must_be_locked():
    path = available_robots()["panda"]
    with pytest.raises(ModelError, match="panda_finger_joint2.*mimic"):
        Robot.from_urdf(path, lock=("panda_finger_joint1",))


def test_floating_planar_and_massless_joints_are_named(tmp_path):
    floating = planar_urdf(extra='<link name="float"/><joint name="fj" type="floating">'
                                 '<parent link="l2"/><child link="float"/></joint>')
    with pytest.raises(ModelError, match="'fj' is a floating joint"):
        Robot.from_urdf(write(tmp_path, floating, "f.urdf"))
    planar_j = planar_urdf(extra='<link name="pl"/><joint name="pj" type="planar">'
                                 '<parent link="l2"/><child link="pl"/><axis xyz="0 0 1"/></joint>')
    with pytest.raises(ModelError, match="'pj' is a planar joint"):
        Robot.from_urdf(write(tmp_path, planar_j, "p.urdf"))
    massless = planar_urdf(extra='<link name="tip"/><joint name="j3" type="revolute">'
                                 '<parent link="l2"/><child link="tip"/><origin xyz="0.4 0 0"/>'
                                 '<axis xyz="1 0 0"/>'
                                 '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>')
    with pytest.raises(ModelError, match="'j3' moves no mass"):
        Robot.from_urdf(write(tmp_path, massless, "m.urdf"))
    bad = planar_urdf().replace(f'izz="{I2}"', 'izz="-1"')
    with pytest.raises(ModelError, match="link 'l2'"):
        Robot.from_urdf(write(tmp_path, bad, "b.urdf"))


def test_unknown_robot_name_and_lock_errors(tmp_path):
    with pytest.raises(ScenarioError, match="robot.*known robot name"):
        Scenario.paper().replace(robot="ur55")
    with pytest.raises(ModelError, match="cannot lock joint 'nope'"):
        Robot.from_urdf(write(tmp_path, planar_urdf()), lock=("nope",))


def test_robots_listing_covers_the_registry():
    found = available_robots()
    assert set(found) == set(ROBOTS)
    assert found["ur5"] is not None and found["panda"] is not None


@pytest.mark.parametrize("name", ["ur5", "panda", "z1", "so100", "double_pendulum"])
def test_default_sine_trajectory_is_inside_the_limits(name):
    robot = load_robot(name)
    traj = SineTrajectory.for_robot(robot)
    t = np.linspace(0.0, 8.0, 4001)
    q, v = traj.position(t), traj.velocity(t)
    assert np.all(q >= robot.lower) and np.all(q <= robot.upper)
    assert np.all(np.abs(v) <= robot.velocity_limit)
    assert np.all(np.abs(traj.acceleration(t)) <= 10.0 + 1e-9)
    # the table the engines read matches the closed forms (row k at t = k h)
    table = traj.table(100, 1e-2)
    n = robot.n
    assert np.allclose(table[:, :n], traj.position(np.arange(101) * 1e-2), atol=1e-14)
    assert np.allclose(table[:, n:2 * n], traj.velocity(np.arange(101) * 1e-2), atol=1e-14)


def test_trajectory_outside_limits_is_refused():
    robot = load_robot("panda")
    with pytest.raises(InvalidParameterError, match="panda_joint2.*inside the limits"):
        SineTrajectory.for_robot(robot, amplitude=(2.0,))
    with pytest.raises(InvalidParameterError, match="velocity limit"):
        SineTrajectory.for_robot(robot, amplitude=(0.2,), frequency=(5.0,))


def test_file_trajectory_spline(tmp_path):
    robot = load_robot("ur5")
    ref = SineTrajectory.for_robot(robot)
    t = np.linspace(0.0, 5.0, 501)
    path = tmp_path / "qd.csv"
    np.savetxt(path, np.column_stack([t, ref.position(t)]), delimiter=",",
               header="t," + ",".join(robot.joint_names), comments="")
    ft = FileTrajectory(path, robot.n)
    tt = np.linspace(0.5, 4.5, 77)
    assert np.allclose(ft.position(tt), ref.position(tt), atol=1e-9)
    assert np.allclose(ft.velocity(tt), ref.velocity(tt), atol=1e-6)
    assert np.allclose(ft.acceleration(tt), ref.acceleration(tt), atol=1e-3)
    npz = tmp_path / "qd.npz"
    np.savez(npz, t=t, q=ref.position(t))
    assert np.allclose(FileTrajectory(npz).position(tt), ft.position(tt), atol=1e-12)
    check_limits(ft, robot, 5.0)
    s = Scenario.paper().replace(robot="ur5", trajectory=str(path), duration=4.0, dt=1e-3)
    assert isinstance(trajectory_of(s, build_plant(s, nominal=True)), FileTrajectory)
    with pytest.raises(InvalidParameterError, match=r"7 joint columns \(it has 6\)"):
        FileTrajectory(path, 7)


def test_per_joint_keys_resolve_and_name_the_robot():
    s = Scenario.paper().replace(robot="ur5")
    assert s.per_joint("kp") == (10.0,) * 6
    assert Scenario.paper().replace(robot="ur5", kd=(1, 2, 3, 4, 5, 6)).per_joint("kd") == \
        (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    with pytest.raises(ScenarioError, match="6 numbers .*ur5"):
        Scenario.paper().replace(robot="ur5", kp=(1, 2, 3))
    with pytest.raises(ScenarioError, match="screw_joint"):
        Scenario.paper().replace(robot="ur5", screw_joint=0)
    with pytest.raises(ScenarioError, match="psi"):
        Scenario.paper().replace(robot="ur5", psi="paper")


def test_gear_adds_armature_and_friction():
    s = Scenario.paper().replace(robot="ur5", gear_ratio=100.0, gear_rotor_inertia=1e-5,
                                 gear_coulomb=2.0, gear_viscous=0.5)
    plant = build_plant(s)
    robot = load_robot("ur5")
    q = robot.reference_coordinates()
    dM = plant.mass_matrix(q) - robot.mass_matrix(q)
    assert np.allclose(dM, np.eye(6) * 100.0**2 * 1e-5, atol=1e-12)
    v = np.linspace(-1, 1, 6)
    fric = plant.bias(q, v) - robot.nonlinear_effects(q, v)
    assert np.allclose(fric, 2.0 * np.sign(v) + 0.5 * v, atol=1e-12)


def test_screw_on_a_prismatic_joint_of_a_urdf_robot(tmp_path):
    """A URDF with a vertical prismatic lift under a revolute joint: the screw's coordinate
    and Lambda act on the lift's row exactly as on the paper's joint 1."""
    text = planar_urdf().replace(
        '<joint name="j1" type="revolute"><parent link="base"/>',
        '<link name="carriage"><inertial><mass value="2.0"/><inertia ixx="1e-3" ixy="0" '
        'ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial></link>'
        '<joint name="lift" type="prismatic"><parent link="base"/><child link="carriage"/>'
        '<axis xyz="0 0 1"/><limit lower="-0.5" upper="0.5" effort="1000" velocity="1"/></joint>'
        '<joint name="j1" type="revolute"><parent link="carriage"/>')
    path = write(tmp_path, text, "lift.urdf")
    s = Scenario.paper().replace(robot=str(path), screw_joint=0, coordinate="nut_position",
                                 iterations=2, duration=1.0, dt=1e-3, controller="pd_plus")
    plant = build_plant(s)
    assert plant.tj == 0 and plant.transmission
    q = np.array([0.1, 0.2, 0.3])
    Mx = Robot.from_urdf(path).mass_matrix(q)
    M = plant.mass_matrix(q, lam=plant.lambda_up)
    assert np.isclose(M[0, 0], Mx[0, 0] * plant.radius * plant.lambda_up)
    exp = run_experiment(s)
    assert exp.status == "ok" and not np.all(np.isnan(exp.trials[0].lam))
    with pytest.raises(ScenarioError, match="screw_joint"):
        Scenario.paper().replace(robot=str(path), screw_joint=1)


@pytest.mark.slow
def test_ur5_regressor_ilc_learns():
    s = Scenario.paper().replace(robot="ur5", controller="regressor_ilc", iterations=4,
                                 duration=2.0, dt=1e-3, disturbance_amplitude=0.0)
    exp = run_experiment(s)
    assert exp.status == "ok" and exp.engine == "pinocchio"
    first, last = exp.trials[0].max_abs_e, exp.trials[-1].max_abs_e
    # at the robot default rate (100 1/s) the largest error falls 3.5x in 4 trials
    # of this 2 s motion; wrist 3 stays where it was (measured 4.59e-3 -> 4.63e-3 rad: the
    # wrists do not learn in a few trials of 2 s, docs/studies.md finding 10)
    assert last.max() < first.max() / 3.0 and np.all(last < 1.05 * first), (first, last)


def test_generalised_eq7_update_is_gamma_yc_transpose_w_from_pinocchio():
    """theta_i(t_k) = theta_{i-1}(t_k) + Gamma [Y_cb, sgn]^T w on a short UR5 run, with Y_cb
    formed here from pin.computeJointTorqueRegressor by polarisation (not the law's, nor
    pinilc's polarisation): Y_c = [Y(q, v + q'_d, 0) - Y(q, v - q'_d, 0)] / 4 + Y(q, 0, 0)."""
    s = Scenario.paper().replace(robot="ur5", iterations=2, duration=0.3, dt=1e-3,
                                 output_rate=1000.0, disturbance_amplitude=0.0)
    exp = run_experiment(s)
    assert exp.status == "ok", exp.message
    robot = load_robot("ur5")
    model, data = robot.model, robot.model.createData()
    cols = list(robot_base_parameters(robot, "full").independent)
    gamma = np.asarray(s.gamma, dtype=float)[0]  # one number: every entry of Gamma
    zero = np.zeros(model.nv)
    prev, cur = exp.trials
    worst = 0.0
    for k in range(0, len(cur.t), 3):
        q, v, vd = cur.q[k], cur.v[k], cur.vd[k]
        reg = [pin.computeJointTorqueRegressor(model, data, q, a, zero).copy()
               for a in (v + vd, v - vd, zero)]
        yc = ((reg[0] - reg[1]) / 4.0 + reg[2])[:, cols]
        w, sigma = cur.edot_law[k], cur.sigma[k]
        expected = prev.theta[k] + gamma * np.append(yc.T @ w, sigma @ w)
        np.testing.assert_allclose(cur.theta[k], expected, rtol=1e-9, atol=1e-12,
                                   err_msg=f"generalised eq. (7) update at sample {k}")
        worst = max(worst, float(np.max(np.abs(cur.theta[k] - prev.theta[k]))))
    assert worst > 1e-6, "theta did not move: the check could not fail"


def test_generalised_eq7_on_the_paper_arm_and_ur5():
    s = Scenario.paper().replace(robot="ur5", iterations=3, duration=1.0, dt=1e-3,
                                 disturbance_amplitude=0.0)
    exp = run_experiment(s)
    assert exp.status == "ok", exp.message
    rank = robot_base_parameters(load_robot("ur5"), "full").rank
    assert exp.trials[0].theta.shape[1] == rank + 1, "theta: one per base parameter + the sign"
    assert np.max(exp.trials[-1].max_abs_e) < np.max(exp.trials[0].max_abs_e)
    # on the paper's arm psi = 'regressor' runs on both engines (the compiled one polarises
    # its generated regressor) and they agree
    p = Scenario.paper().replace(psi="regressor", iterations=2, duration=0.5, dt=1e-4)
    e2 = run_experiment(p)
    e3 = run_experiment(p.replace(engine="pinocchio"))
    assert e2.engine == "compiled" and e2.status == "ok" and e3.status == "ok", e2.message
    for a, b in zip(e2.trials, e3.trials, strict=True):
        assert np.allclose(a.q, b.q, rtol=0, atol=1e-9) and np.allclose(a.theta, b.theta,
                                                                         rtol=1e-9, atol=1e-9)


def test_plant_without_screw_has_no_transmission():
    plant = Plant(load_robot("ur5"), None)
    assert plant.tj == -1 and not plant.transmission and plant.scale == 1.0


def test_cli_lists_the_robots(capsys):
    from pinilc.cli import main

    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    for name in ("ur5", "panda", "double_pendulum_continuous"):
        assert name in out
    assert "ur5_robot.urdf" in out


def test_saved_robot_result_loads_back(tmp_path):
    from pinilc.sim.results.experiment import Experiment

    s = Scenario.paper().replace(robot="ur5", controller="pd", iterations=2, duration=0.2,
                                 dt=1e-3, output_rate=100.0)
    exp = run_experiment(s)
    back = Experiment.load(exp.save(tmp_path / "r"))
    assert back.scenario == s and back.trials[0].q.shape == (20, 6)
    assert np.array_equal(back.metric_array("max_abs_e"), exp.metric_array("max_abs_e"))


@pytest.mark.parametrize("controller", ["pd", "pd_plus", "computed_torque", "arimoto_ilc",
                                        "regressor_ilc", "adaptive_ilc",
                                        "adaptive_ilc_regressor"])
def test_every_controller_runs_on_the_panda(controller):
    s = Scenario.paper().replace(robot="panda", controller=controller, iterations=2,
                                 duration=2.0, dt=1e-3, output_rate=100.0)
    exp = run_experiment(s)
    assert exp.status == "ok", exp.message
    assert exp.engine == "pinocchio" and exp.trials[0].q.shape[1] == 7
    # (how well each does is the study's business: PD with Kp = 10 N m/rad against the
    # Panda's gravity ends 2.4 rad off on joint 2; here: finite, sized and in the limits)
    assert np.all(np.isfinite(exp.trials[-1].q))
    assert exp.trials[-1].max_abs_e.shape == (7,)


def test_robust_updates_of_the_generalised_law_on_the_ur5():
    base = Scenario.paper().replace(robot="ur5", iterations=2, duration=1.0, dt=1e-3)
    plain = run_experiment(base)
    for extra in (dict(adaptation="projection", theta_bound=1e6),
                  dict(adaptation="leakage", leakage=0.0),
                  dict(adaptation="deadzone", deadzone=0.0)):
        exp = run_experiment(base.replace(**extra))
        # the neutral setting of each variant is eq. (7) itself, bit for bit
        for a, b in zip(plain.trials, exp.trials, strict=True):
            assert np.array_equal(a.q, b.q), extra
    proj = run_experiment(base.replace(adaptation="projection", theta_bound=0.5))
    assert proj.status == "ok" and np.max(np.abs(proj.trials[-1].theta)) <= 0.5


def test_regressor_ilc_on_a_motion_too_short_to_excite_its_parameters():
    """The Panda's 1 s motion (cond(Fbar) ~ 1e10): the update drops
    the directions below FBAR_RCOND and the run says so in its message. At rate 20; at the
    default 100 1/s see the next test."""
    s = Scenario.paper().replace(robot="panda", controller="regressor_ilc", duration=1.0,
                                 dt=1e-3, iterations=6, regressor_rate=20.0,
                                 disturbance_amplitude=0.0)
    exp = run_experiment(s)
    assert exp.status == "ok", exp.message
    assert "not adapted" in exp.message and "cond of the kept part" in exp.message, exp.message
    first, last = exp.trials[0].max_abs_e, exp.trials[-1].max_abs_e
    # learns and stays bounded: the largest error falls, no joint's doubles
    # (measured: 24.2 -> 8.4 mrad; joint 4 5.96 -> 8.42, the only one that grows. Joint 5
    # passes through 2.4x its first error in iteration 3, 1.9x without the normalised step)
    assert last.max() < first.max() and np.all(last < 2.0 * first), \
        f"max|e| per joint: first {first}, last {last}"


@pytest.mark.parametrize("duration, iterations", [(1.0, 10), (0.05, 10)],
                         ids=["panda-1s", "ur5-50ms"])
def test_regressor_ilc_at_its_default_rate_learns_on_badly_excited_motions(duration,
                                                                          iterations):
    """At the default 100 1/s the Panda's 1 s motion (rho = 3.83 on the desired motion)
    diverges in iteration 2 and the UR5's 50 ms motion (21 of 36 directions unexcited) in
    iteration 1 without the update's normalised step (STEP_RHO_MAX). With it both learn and
    stay bounded. Measured (dt 1 ms, no disturbance): the Panda's largest error 13.0 -> 1.22
    mrad, every joint within 2x of its first; the UR5's 10.7 -> 1.17 mrad, every joint falls."""
    robot = "panda" if duration == 1.0 else "ur5"
    s = Scenario.paper().replace(robot=robot, controller="regressor_ilc", duration=duration,
                                 dt=1e-3, iterations=iterations, disturbance_amplitude=0.0)
    exp = run_experiment(s)
    assert exp.status == "ok", exp.message
    first, last = exp.trials[0].max_abs_e, exp.trials[-1].max_abs_e
    assert last.max() < first.max() / 5 and np.all(last < 2.0 * first), \
        f"max|e| per joint: first {first}, last {last}"
    # the run says where the normalisation acted; on the Panda's motion the desired motion
    # itself has rho above STEP_RHO_MAX (measured 3.83), the UR5's 50 ms motion not (0.925)
    assert "the update's step was normalised to r = 1.9 at" in exp.message, exp.message
    from pinilc.control.regressor_ilc import STEP_RHO_MAX, RegressorILC
    from pinilc.sim.plants.build import build_plant

    rho = RegressorILC.from_scenario(s, build_plant(s, nominal=True)).step_rho
    assert rho == pytest.approx(3.83 if robot == "panda" else 0.925, rel=2e-2)
    assert ("reaches rho" in exp.message) == (rho > STEP_RHO_MAX), exp.message


def test_without_the_normalised_step_the_short_panda_motion_diverges(monkeypatch):
    """The normalisation is what keeps the previous test bounded: with STEP_RHO_MAX lifted,
    the same run diverges in iteration 2 (a status, not NaN arrays)."""
    from pinilc.control import regressor_ilc

    monkeypatch.setattr(regressor_ilc, "STEP_RHO_MAX", float("inf"))
    s = Scenario.paper().replace(robot="panda", controller="regressor_ilc", duration=1.0,
                                 dt=1e-3, iterations=2, disturbance_amplitude=0.0)
    exp = run_experiment(s)
    assert exp.status == "diverged", exp.message


def test_loading_a_result_whose_robot_is_gone_says_so(tmp_path, monkeypatch):
    """A result made from a URDF file holds its copy: deleting the file changes
    nothing. A result whose robot cannot be loaded here (a named robot whose package is not
    installed) says exactly that, not "not a valid scenario"."""
    from pinilc.errors import OptionalDependencyError
    from pinilc.model import robots
    from pinilc.sim.results.experiment import Experiment

    urdf = tmp_path / "planar2.urdf"
    urdf.write_text(planar_urdf(), encoding="utf-8")
    s = Scenario.paper().replace(robot=str(urdf), iterations=1, duration=0.05, dt=1e-3,
                                 output_rate=100.0)
    out = run_experiment(s).save(tmp_path / "result")
    assert Experiment.load(out).iterations == 1
    urdf.unlink()
    assert Experiment.load(out).iterations == 1  # from the result's own copy

    def missing(*args, **kwargs):
        raise OptionalDependencyError("example-robot-data", "robots", "The robot")

    monkeypatch.setattr(robots, "load_robot", missing)
    with pytest.raises(ModelError, match=r"robot '.*' is not installed or cannot "
                                         r"be loaded here .*the result files are fine"):
        Experiment.load(out)


@pytest.mark.skipif(not available_robots().get("ur5"), reason="example-robot-data missing")
def test_length_scale_of_a_urdf_robot_scales_m_by_k2_and_g_by_k():
    """Every length times k, masses kept, inertias about the centres of mass times k^2:
    kinetic energy scales by k^2 and potential energy by k, so M(q) -> k^2 M(q) and
    G(q) -> k G(q) exactly (rel. 1e-12) at seeded configurations."""
    ur5 = load_robot("ur5")
    k = 1.2
    big = ur5.with_length_scale(k)
    rng = np.random.default_rng(21)
    for _ in range(3):
        q = rng.uniform(-2.0, 2.0, ur5.n)
        np.testing.assert_allclose(big.mass_matrix(q), k * k * ur5.mass_matrix(q), rtol=1e-12,
                                   atol=1e-12, err_msg="M of the scaled UR5 vs k^2 M")
        np.testing.assert_allclose(big.gravity(q), k * ur5.gravity(q), rtol=1e-12, atol=1e-12,
                                   err_msg="G of the scaled UR5 vs k G")
    s = Scenario.paper().replace(robot="ur5", plant_length_scale=k)
    plant, nominal = build_plant(s), build_plant(s, nominal=True)
    q = np.full(ur5.n, 0.3)
    np.testing.assert_allclose(plant.arm.gravity(q), k * nominal.arm.gravity(q), rtol=1e-12,
                               atol=1e-12, err_msg="the scenario's plant is the scaled robot")
    with pytest.raises(ScenarioError, match="one number for a robot"):
        Scenario.paper().replace(robot="ur5", plant_length_scale=[1.2, 1.1])
