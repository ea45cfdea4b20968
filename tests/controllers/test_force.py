"""controllers/force.py: the sensorless force controller (the coupling as a force sensor)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import softrigid.envs as se
from episodes import run_episode
from softrigid.controllers import (
    CollocatedPD,
    SensorlessForcePID,
)


def test_force_control_with_the_plants_model_is_exact():
    env = gym.make("softrigid/TestbedForce-v0", coupling="neo_hookean", target=1.5)
    policy = SensorlessForcePID.for_env(env)
    traj, metrics = run_episode(env, policy)
    assert metrics["force_error_rel"] < 0.01
    assert metrics["force_estimate_error_rel"] < 0.01
    # and the observation never carried the force: it is [q, q', F_d], whatever the force
    obs, _ = env.reset(seed=0)
    for _ in range(200):
        obs, _, _, _, info = env.step(policy(obs))
    q, qd = env.unwrapped.state
    np.testing.assert_array_equal(obs, np.concatenate([q, qd, [1.5]]))
    assert info["contact_force"] > 0.5  # pressing, and none of it in the observation


def test_force_control_under_model_mismatch_stays_bounded():
    """Plant neo-Hookean, controller linear (the paper's hardware situation; paper: < 15 %)."""
    env = gym.make("softrigid/TestbedForce-v0", coupling="neo_hookean")
    policy = SensorlessForcePID.for_env(env, coupling="linear")
    assert isinstance(policy.model.couplings[0].model, se.Linear)
    traj, metrics = run_episode(env, policy)
    # measured here: 0.21 at F_d = 1 N; the estimate is off by the same amount
    assert metrics["force_error_rel"] == pytest.approx(0.21, abs=0.05)
    assert np.all(np.isfinite(traj.tau)) and np.abs(traj.qd[-100:]).max() < 1e-3  # settled


def test_force_integrator_anti_windup():
    env = gym.make("softrigid/TestbedForce-v0", target=1.0, model={"torque_limit": 0.05})
    policy = SensorlessForcePID.for_env(env, K_I=5.0, integral_limit=0.5)
    run_episode(env, policy)
    # saturated towards the wall the whole time: conditional integration kept the integral at
    # zero (the clamp alone would have let it grow to integral_limit / K_I = 0.1)
    assert abs(policy.K_I * policy._integral[0]) <= 0.5 + 1e-12
    assert policy._integral[0] == 0.0
    # and unsaturated it does integrate (so the zero above is the anti-windup's doing)
    free = gym.make("softrigid/TestbedForce-v0", target=1.0)
    policy = SensorlessForcePID.for_env(free, K_I=5.0, integral_limit=0.5)
    obs, _ = free.reset(seed=0)
    for _ in range(20):
        obs, *_ = free.step(policy(obs))
    assert abs(policy._integral[0]) > 1e-3


def test_bad_force_gains_and_wrong_env():
    env = gym.make("softrigid/TestbedForce-v0")
    with pytest.raises(ValueError, match="K_I=-0.1 is out of range; expected a finite number >= 0"):
        SensorlessForcePID.for_env(env, K_I=-0.1)
    with pytest.raises(ValueError, match="task is 'force'"):
        CollocatedPD.for_env(env)
    with pytest.raises(ValueError, match="needs a force task"):
        SensorlessForcePID.for_env(gym.make("softrigid/Testbed-v0"))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"K_P": "0.1"}, r"K_P='0.1' is not a number"),
        ({"K_D": True}, r"K_D=True is not a number"),
        ({"K_I": float("nan")}, r"K_I=nan is not finite"),
        ({"integral_limit": -1}, r"integral_limit=-1 is out of range"),
        (
            {"contact_radius": 0.0},
            r"contact_radius=0.0 is out of range; expected a finite number > 0",
        ),
        ({"contact_radius": np.bool_(True)}, r"contact_radius=.*True.* is not a number"),
    ],
)
def test_force_pid_refuses_bad_gains_by_name(kwargs, message):
    """Issue 20: the force PID's gains and radius checked like every other number (by name)."""
    env = gym.make("softrigid/TestbedForce-v0")
    with pytest.raises(ValueError, match=message):
        SensorlessForcePID.for_env(env, **kwargs)


def test_force_pid_takes_numpy_scalar_gains():
    """Issue 20: np.float64 gains (what a sweep or a YAML-through-NumPy pipeline hands over)."""
    env = gym.make("softrigid/TestbedForce-v0")
    numpy_gains = SensorlessForcePID.for_env(
        env, K_P=np.float64(0.02), K_I=np.float32(0.2), K_D=np.int64(0)
    )
    plain = SensorlessForcePID.for_env(env, K_P=0.02, K_I=float(np.float32(0.2)), K_D=0.0)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(numpy_gains(obs), plain(obs))
    assert isinstance(numpy_gains.K_P, float)


def test_force_pid_says_so_when_the_batch_size_changes_mid_episode():
    """Issue 20: the integrals restart on a new batch size: with a warning, not silently."""
    env = gym.make("softrigid/TestbedForce-v0")
    policy = SensorlessForcePID.for_env(env)
    obs, _ = env.reset(seed=0)
    policy(np.vstack([obs, obs]))
    with pytest.warns(RuntimeWarning, match="a batch of 3 observations after 2"):
        policy(np.vstack([obs, obs, obs]))
    policy.reset()
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        policy(obs)  # after reset(): a new batch size is a new start, no warning
