"""Every pinilc error survives pickling (a study's or sweep's worker hands its error to the
parent process; an unpicklable one broke the process pool: BrokenProcessPool)."""

from __future__ import annotations

import pickle
from concurrent.futures import ProcessPoolExecutor

import pytest

from pinilc import errors

EXAMPLES = [
    errors.InvalidParameterError("kp", -1.0, "a positive number", "scenario"),
    errors.ShapeError("q", [1, 2], "3 numbers"),
    errors.ScenarioError("dt", 0.0, "a positive number"),
    errors.ModelError("arm.urdf", "no joints"),
    errors.SimulationError("step", "diverged at t = 1 s"),
    errors.ResultFormatError("not a result"),
    errors.OutputError("/tmp/x", "is a file"),
    errors.ResourceLimitError("sweep", "memory", "2 GiB", "1 GiB", "use fewer seeds"),
    errors.OptionalDependencyError("mujoco", "mujoco", "The MuJoCo plant"),
]


def test_every_error_class_has_an_example():
    classes = {c for c in vars(errors).values()
               if isinstance(c, type) and issubclass(c, errors.PinilcError)}
    assert classes - {errors.PinilcError} <= {type(e) for e in EXAMPLES}


@pytest.mark.parametrize("error", EXAMPLES, ids=lambda e: type(e).__name__)
def test_errors_pickle_with_message_and_attributes(error):
    back = pickle.loads(pickle.dumps(error))
    assert type(back) is type(error)
    assert str(back) == str(error)
    assert back.__dict__ == error.__dict__


def _raise_in_worker():
    raise errors.InvalidParameterError("kp", -1.0, "a positive number")


def test_an_error_raised_in_a_worker_process_reaches_the_parent():
    with ProcessPoolExecutor(max_workers=1) as pool:
        with pytest.raises(errors.InvalidParameterError, match="`kp` = -1.0 is invalid"):
            pool.submit(_raise_in_worker).result()
