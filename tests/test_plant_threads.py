"""A Plant's Pinocchio Data belongs to its caller, as a Robot's does: one per thread by default
(``Plant.data``), or one the caller owns (``Plant.create_data()`` passed as ``data=``), so
threads sharing one plant do not overwrite each other's results."""

from __future__ import annotations

import copy
import pickle
import threading

import numpy as np
import pinocchio as pin
import pytest
from test_robot_threads import count_wrong_in_two_threads

from pinilc.model.arm import Arm
from pinilc.model.plant import Plant
from pinilc.model.screw import ScrewNut

#: evaluations per thread (as tests/test_robot_threads.py): with a 1 us switch interval one Data
#: shared by both threads is overwritten between Pinocchio's call and the read of its result in
#: some of them (measured on one shared Data: 12 to 186 of 60000 per thread)
ITERATIONS = 60000


def _plant():
    return Plant(Arm.paper(), ScrewNut.paper(), "screw_angle")


def _mass(plant, q, data):
    """M(q) of the Pinocchio model as an inner loop computes it: crba into a Data, the result
    read from the Data."""
    d = plant.data if data is None else data
    pin.crba(plant.model, d, plant.configuration(q))
    m = np.array(d.M)
    return np.triu(m) + np.triu(m, 1).T


@pytest.mark.parametrize("own", [False, True], ids=["per-thread", "create_data"])
def test_two_threads_compute_m_of_q_on_one_plant(own):
    plant = _plant()
    qs = [np.array([0.5, 0.3, 1.2]), np.array([-0.4, -1.0, 2.5])]
    expected = [(_mass(plant, q, plant.model.createData()), plant.mass_matrix(q)) for q in qs]
    assert not np.allclose(expected[0][1], expected[1][1])

    def prepare(i):
        data = plant.create_data() if own else None
        return data, ({"data": data} if own else {})

    def correct(i, state):
        data, kw = state
        return (np.array_equal(_mass(plant, qs[i], data), expected[i][0])
                and np.array_equal(plant.mass_matrix(qs[i], **kw), expected[i][1]))

    wrong = count_wrong_in_two_threads(prepare, correct, ITERATIONS)
    assert wrong == [0, 0], f"wrong M(q) in {wrong} of {ITERATIONS} evaluations per thread"


def test_each_thread_has_its_own_plant_data_and_a_created_one_is_new():
    plant = _plant()
    seen = []
    t = threading.Thread(target=lambda: seen.append(plant.data))
    t.start()
    t.join()
    assert plant.data is plant.data  # one per thread, kept
    assert seen[0] is not plant.data
    assert plant.create_data() is not plant.create_data()


def test_plant_data_argument_gives_the_same_numbers():
    plant = _plant()
    q, v, a = np.array([0.2, 0.4, 0.9]), np.array([0.3, -0.2, 0.5]), np.array([1.0, 2.0, -3.0])
    data = plant.create_data()
    for name, args in (("mass_matrix", (q,)), ("bias", (q, v)), ("coriolis_matrix", (q, v)),
                       ("gravity", (q, 0.2)), ("inverse_dynamics", (q, v, a)),
                       ("forward_dynamics", (q, v, a)), ("kinetic_energy", (q, v))):
        method = getattr(plant, name)
        assert np.array_equal(method(*args, data=data), method(*args)), name


def test_plant_copies_and_pickles_have_their_own_data():
    plant = _plant()
    q = np.array([0.1, 0.3, 0.7])
    for other in (copy.copy(plant), pickle.loads(pickle.dumps(plant))):
        assert other.data is not plant.data
        np.testing.assert_array_equal(other.mass_matrix(q), plant.mass_matrix(q))
