"""envs/disturbance.py: a disturbance schedule pushes the unactuated link, given at make, at reset
or as a callable."""

from __future__ import annotations

import re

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


def _pulse(torque, joint=0):
    return [{"joint": joint, "start": 0, "duration": 1, "torque": torque}]


@pytest.mark.parametrize(
    ("env_id", "torque", "bound"),
    [
        ("softrigid/Finger-v0", 1e300, "100"),
        ("softrigid/Finger-v0", 1e6, "100"),
        ("softrigid/Finger-v0", -101.0, "100"),
        ("softrigid/Flipper-v0", 3000.0, "50"),
        ("softrigid/Testbed-v0", 21.0, "20"),
    ],
    ids=["P4-22-finger-1e300", "P4-22-finger-1e6", "finger-negative", "flipper", "testbed"],
)
def test_a_pulse_beyond_ten_torque_limits_is_refused_at_construction_and_reset(
    env_id, torque, bound
):
    """Probe 4 row 22: 1e300 (and 1e6) N m was accepted and the first step terminated blaming dt
    and substeps. Now refused when the env is made and at reset, naming the bound."""
    message = (
        rf"disturbance pulse torque={re.escape(repr(torque))} N m is more than 10 times the "
        rf"actuators' torque limit .*: expected \|torque\| <= {bound} N m"
    )
    with pytest.raises(ValueError, match=message):
        gym.make(env_id, disturbance=_pulse(torque))
    env = gym.make(env_id)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.reset(seed=0, options={"disturbance": _pulse(torque)})
    with pytest.raises(ValueError, match=message):
        gym.make_vec(env_id, num_envs=2).reset(seed=0, options={"disturbance": _pulse(torque)})


@pytest.mark.parametrize(
    ("pulse", "words"),
    [
        # probe 5, low list: accepted, a pulse that never comes within any episode
        ({"start": 1e300}, r"start=1e\+300 s is out of range: expected \|start\| <= 1e\+06 s"),
        ({"start": 1e6 + 1}, r"start=1000001.0 s is out of range"),
        ({"start": -1e300}, r"start=-1e\+300 s is out of range"),
        ({"duration": 1e300}, r"duration=1e\+300 s is out of range"),
    ],
    ids=["start-1e300", "start-above-bound", "start-minus-1e300", "duration-1e300"],
)
def test_a_pulse_beyond_the_longest_episode_is_refused_at_construction_and_reset(pulse, words):
    item = {"joint": 0, "start": 0.0, "duration": 1.0, "torque": 1.0, **pulse}
    with pytest.raises(ValueError, match=rf"disturbance pulse {words}"):
        gym.make("softrigid/Finger-v0", disturbance=[item])
    env = gym.make("softrigid/Finger-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=words):
        env.reset(seed=0, options={"disturbance": [item]})
    with pytest.raises(ValueError, match=words):
        gym.make_vec("softrigid/Finger-v0", num_envs=2).reset(
            seed=0, options={"disturbance": [item]}
        )


def test_a_pulse_at_the_time_bound_is_taken():
    pulse = se.Pulse(joint=0, start=1e6, duration=1e6, torque=1.0)
    env = gym.make("softrigid/Finger-v0", disturbance=[pulse])
    env.reset(seed=0)
    env.step(np.zeros(2))


def test_a_callable_disturbance_beyond_the_bound_is_refused_when_it_returns_it():
    """The same bound on a schedule f(t): checked at the step where it returns the torque."""
    env = gym.make("softrigid/Finger-v0", disturbance=lambda t: [0.0, 0.0, 1e6 if t > 0.005 else 0])
    env.reset(seed=0)
    env.step(np.zeros(2, dtype=np.float32))
    with pytest.raises(
        ValueError, match=r"disturbance callable at t=0.01: its torque=1000000.0 N m"
    ):
        env.step(np.zeros(2, dtype=np.float32))


def test_a_pulse_at_the_bound_runs_and_pushes():
    """100 N m on Finger-v0 (10 times its 10 N m actuators) is accepted, stays finite and moves
    the joint it names."""
    still = gym.make("softrigid/Finger-v0")
    pushed = gym.make("softrigid/Finger-v0", disturbance=_pulse(100.0, joint=2))
    a, _ = still.reset(seed=0)
    b, _ = pushed.reset(seed=0)
    for _ in range(3):
        a, *_ = still.step(np.zeros(2, dtype=np.float32))
        b, _, terminated, _, _ = pushed.step(np.zeros(2, dtype=np.float32))
        assert not terminated
    assert np.all(np.isfinite(b)) and abs(b[2] - a[2]) > 0.01
