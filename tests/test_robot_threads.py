"""A Robot's Pinocchio Data belongs to its caller: one per thread by default (``Robot.data``),
or one the caller owns (``Robot.create_data()`` passed as ``data=``), so threads sharing a cached
robot (``load_robot``) do not overwrite each other's results."""

from __future__ import annotations

import copy
import pickle
import sys
import threading

import numpy as np
import pinocchio as pin
import pytest

from pinilc.model.arm import Arm
from pinilc.model.robots import available_robots, load_robot

#: M(q) evaluations per thread: with a 1 us switch interval one Data shared by both threads is
#: overwritten between ``pin.crba`` and the read of ``data.M`` in a few of 10^4 of them
#: (measured: 5 and 8 of 20000)
ITERATIONS = 20000


def _robot():
    if available_robots().get("ur5") is None:
        return Arm.paper()
    return load_robot("ur5")


def _mass(robot, q, data):
    """M(q) as an inner loop computes it: Pinocchio on the robot's model and a Data, the
    result read from the Data."""
    pin.crba(robot.model, data if data is not None else robot.data, robot.configuration(q))
    m = np.array((data if data is not None else robot.data).M)
    return np.triu(m) + np.triu(m, 1).T


def count_wrong_in_two_threads(prepare, correct, iterations: int = ITERATIONS) -> list:
    """Threads i = 0, 1, started together at a 1 us switch interval, each evaluate
    ``correct(i, prepare(i))`` ``iterations`` times: the number of False per thread (an
    exception in a thread fails the test)."""
    wrong, errors = [0, 0], []
    start = threading.Barrier(2)

    def work(i):
        try:
            state = prepare(i)
            start.wait()
            for _ in range(iterations):
                if not correct(i, state):
                    wrong[i] += 1
        except Exception as e:  # noqa: BLE001 - reported below, in the test's thread
            errors.append(e)
            start.abort()

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(interval)
    assert not errors, errors
    return wrong


@pytest.mark.parametrize("own", [False, True], ids=["per-thread", "create_data"])
def test_two_threads_compute_m_of_q_on_one_cached_robot(own):
    robot = _robot()
    rng = np.random.default_rng(0)
    qs = [rng.uniform(-1.0, 1.0, robot.n) for _ in range(2)]
    expected = [robot.mass_matrix(q) for q in qs]
    assert not np.allclose(expected[0], expected[1])

    def prepare(i):
        data = robot.create_data() if own else None
        return data, ({"data": data} if own else {})

    def correct(i, state):
        data, kw = state
        return (np.array_equal(_mass(robot, qs[i], data), expected[i])
                and np.array_equal(robot.mass_matrix(qs[i], **kw), expected[i]))

    wrong = count_wrong_in_two_threads(prepare, correct)
    assert wrong == [0, 0], f"wrong M(q) in {wrong} of {ITERATIONS} evaluations per thread"


def test_each_thread_has_its_own_data_and_a_created_one_is_new():
    robot = _robot()
    seen = []
    t = threading.Thread(target=lambda: seen.append(robot.data))
    t.start()
    t.join()
    assert robot.data is robot.data  # one per thread, kept
    assert seen[0] is not robot.data
    assert robot.create_data() is not robot.create_data()


def test_data_argument_gives_the_same_numbers():
    robot = _robot()
    rng = np.random.default_rng(1)
    q, v, a = (rng.uniform(-1.0, 1.0, robot.n) for _ in range(3))
    data = robot.create_data()
    for name, args in (("mass_matrix", (q,)), ("coriolis_matrix", (q, v)), ("gravity", (q,)),
                       ("nonlinear_effects", (q, v)), ("inverse_dynamics", (q, v, a)),
                       ("forward_dynamics", (q, v, a)), ("regressor", (q, v, a)),
                       ("coriolis_regressor", (q, v, a)), ("kinetic_energy", (q, v))):
        method = getattr(robot, name)
        assert np.array_equal(method(*args, data=data), method(*args)), name


def test_copies_and_pickles_have_their_own_data():
    robot = _robot()
    q = np.full(robot.n, 0.3)
    for other in (copy.copy(robot), pickle.loads(pickle.dumps(robot)),
                  robot.with_inertia_scale(np.ones(robot.n))):
        assert other.data is not robot.data
        np.testing.assert_array_equal(other.mass_matrix(q), robot.mass_matrix(q))
