"""envs/disturbance.py: a disturbance schedule pushes the unactuated link, given at make, at reset
or as a callable."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import softrigid.envs as se
from tolerances import SAME_FORMULA


def test_disturbance_pulse_on_the_unactuated_link():
    pulse = se.Pulse(joint=1, start=0.5, duration=0.2, torque=0.02)

    def run(**kwargs):
        env = gym.make("softrigid/Testbed-v0", **kwargs.pop("make", {}))
        env.reset(seed=0, **kwargs)
        return np.array([env.step(np.zeros(1))[0][:2] for _ in range(150)])

    quiet = run()
    pushed = run(make={"disturbance": [pulse]})
    by_option = run(options={"disturbance": [pulse]})
    np.testing.assert_array_equal(pushed, by_option)
    np.testing.assert_array_equal(pushed[:50], quiet[:50])  # nothing before t = 0.5 s
    assert pushed[69, 1] > quiet[69, 1] + 0.01  # link 2 pushed during the pulse
    # a callable schedule gives the same torque
    by_callable = run(make={"disturbance": lambda t: [0.0, 0.02 if 0.5 <= t < 0.7 else 0.0]})
    np.testing.assert_allclose(by_callable, pushed, atol=SAME_FORMULA)


@pytest.mark.parametrize(
    ("joint", "message"),
    [
        # probe 4 row 7: a bool is an int to Python but indexed the joints as a mask
        (True, r"joint=True is not an integer joint index; expected 0 <= joint < 3"),
        (False, r"joint=False is not an integer joint index"),
        (np.bool_(True), r"joint=.*True.* is not an integer joint index"),
        (1.0, r"joint=1.0: expected 0 <= joint < 3"),
        (3, r"joint=3: expected 0 <= joint < 3"),
    ],
)
def test_disturbance_pulse_refuses_a_joint_that_is_not_an_index(joint, message):
    pulse = {"joint": joint, "start": 0, "duration": 1, "torque": 1}
    with pytest.raises(ValueError, match=message):
        gym.make("softrigid/Finger-v0", disturbance=[pulse]).reset(seed=0)


def test_disturbance_pulse_takes_numpy_integer_joints():
    """A joint index from NumPy (np.int64) is still an index: the same push as the int."""

    def run(joint):
        env = gym.make("softrigid/Testbed-v0", disturbance=[se.Pulse(joint, 0.0, 0.2, 0.02)])
        env.reset(seed=0)
        return np.array([env.step(np.zeros(1))[0][:2] for _ in range(10)])

    np.testing.assert_array_equal(run(np.int64(1)), run(1))
