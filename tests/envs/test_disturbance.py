"""envs/disturbance.py: a disturbance schedule pushes the unactuated link, given at make, at reset
or as a callable."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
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
