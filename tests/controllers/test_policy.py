"""controllers/policy.py: the Policy contract (one batch path for single and batched observations)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from softrigid.controllers import (
    CollocatedPD,
    SensorlessForcePID,
)


def _observations(env_id, coupling, count=5):
    obs = []
    for i in range(count):
        env = gym.make(env_id, coupling=coupling, random_start=True, random_target=True)
        o, _ = env.reset(seed=i)
        for _ in range(3):
            o, *_ = env.step(np.full(env.action_space.shape, 0.01))
        obs.append(o)
    return env, np.array(obs)


@pytest.mark.parametrize("coupling", ["linear", "distance", "rejection", "neo_hookean"])
def test_batched_and_single_actions_agree(coupling):
    for env_id, makers in {
        "softrigid/Finger-v0": [
            lambda e, c=c: CollocatedPD.for_env(e, 1.0, 0.5, c)
            for c in ("feedforward", "feedback", "none")
        ],
        "softrigid/Flipper-v0": [lambda e: CollocatedPD.for_env(e, 2.0, 0.3, "feedforward")],
        "softrigid/TestbedForce-v0": [lambda e: SensorlessForcePID.for_env(e)],
    }.items():
        env, obs = _observations(env_id, coupling)
        for make in makers:
            batch = make(env)(obs)
            single = np.array([make(env)(o) for o in obs])
            assert batch.shape == (len(obs), env.action_space.shape[0])
            np.testing.assert_allclose(batch, single, rtol=1e-12, atol=1e-12)
            action, state = make(env).predict(obs, episode_start=np.ones(len(obs), bool))
            np.testing.assert_allclose(action, single, rtol=1e-12, atol=1e-12)
            assert state is None


def test_wrong_observation_shape_is_refused():
    env = gym.make("softrigid/Finger-v0")
    policy = CollocatedPD.for_env(env)
    with pytest.raises(ValueError, match=r"expected \(8,\) or \(B, 8\)"):
        policy(np.zeros(5))


@pytest.mark.parametrize("policy_kind", ["force", "pd"])
def test_a_non_finite_observation_is_refused_and_leaves_the_state_alone(policy_kind):
    """Issue 20: a NaN observation used to poison the force PID's integral until reset."""
    env_id = "softrigid/TestbedForce-v0" if policy_kind == "force" else "softrigid/Finger-v0"
    env = gym.make(env_id)
    make = SensorlessForcePID.for_env if policy_kind == "force" else CollocatedPD.for_env
    policy, fresh = make(env), make(env)
    obs, _ = env.reset(seed=0)
    policy(obs)
    fresh(obs)
    bad = obs.copy()
    bad[1] = np.nan
    with pytest.raises(ValueError, match=r"non-finite observation \(nan at row 0, element 1\)"):
        policy(bad)
    with pytest.raises(ValueError, match="non-finite observation"):
        policy.predict(np.vstack([obs, bad * np.inf]))
    np.testing.assert_array_equal(policy(obs), fresh(obs))  # the refused calls changed nothing


@pytest.mark.parametrize("bad", ["abc", [True] * 8, np.array(["1"] * 8)])
def test_an_observation_that_is_not_numbers_is_refused_in_our_words(bad):
    """Issue 20, probe 4 row 23: a string observation got numpy's "could not convert string to
    float"; a bool one was read as 0/1 rad."""
    policy = CollocatedPD.for_env(gym.make("softrigid/Finger-v0"))
    with pytest.raises(
        ValueError, match=r"CollocatedPD got an observation of dtype .*expected real numbers"
    ):
        policy(bad)


@pytest.mark.parametrize(
    "bad, words",
    [
        # probe 5 row 10: numpy's "inhomogeneous shape" message
        ([[1, 2], [3]], r"not a \(5,\) or \(B, 5\) array of numbers .*rows differ in length"),
        ([[1, 2, 3, 4, 5], [1, 2]], r"not a \(5,\) or \(B, 5\) array of numbers"),
        # probe 5 row 10: taken with only numpy's "Casting complex values to real" warning
        (np.full(5, 1 + 2j), r"dtype complex128 .*expected real numbers, shape \(5,\)"),
        ([0.1, 0.2, 0.3, 0.4, 1j], r"dtype complex128 .*expected real numbers"),
    ],
)
@pytest.mark.parametrize("call", ["call", "predict"])
def test_a_ragged_or_complex_observation_is_refused_in_our_words(bad, words, call):
    """Issue 20, probe 5 row 10: one check every policy shares (Policy._as_batch)."""
    policy = SensorlessForcePID.for_env(gym.make("softrigid/TestbedForce-v0"))
    act = policy if call == "call" else policy.predict
    with pytest.raises(ValueError, match=rf"^SensorlessForcePID got an observation .*{words}"):
        act(bad)
