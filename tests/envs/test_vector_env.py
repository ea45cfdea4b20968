"""envs/vector_env.py: the native vector env's own promises (info masks, per-copy termination
reasons, threading by batch size)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import softrigid.envs as se


def test_vector_env_info_masks_and_make_vec_default():
    venv = gym.make_vec("softrigid/Finger-v0", num_envs=3)
    assert isinstance(venv.unwrapped, se.FingerVectorEnv)  # the vector entry point is the default
    venv.reset(seed=0)
    _, _, _, _, info = venv.step(np.zeros((3, 2)))
    assert info["energy"].shape == (3,) and info["_energy"].all()
    assert info["q_u_eq"].shape == (3, 1)


def test_vector_env_gives_the_reason_of_the_copies_that_ended_only():
    """Copies pushed out of the neo-Hookean model's range end with the single env's reason; the
    others, on the same step, have an empty one."""
    kw = dict(coupling="neo_hookean", model={"coupling_stiffness": 1e-6, "dt": 0.05, "substeps": 1})
    venv = gym.make_vec(
        "softrigid/Testbed-v0", num_envs=4, vectorization_mode="vector_entry_point", **kw
    )
    venv.reset(seed=0)
    push = np.array([[2.0], [0.0], [2.0], [0.0]])
    for _ in range(200):
        _, _, terminated, _, info = venv.step(push)
        if terminated.any():
            break
    assert terminated.tolist() == [True, False, True, False]
    reasons = info["termination_reason"]
    assert reasons[1] == reasons[3] == ""
    env = gym.make("softrigid/Testbed-v0", **kw)
    env.reset(seed=0)
    for _ in range(200):
        *_, single_terminated, _, single_info = env.step(np.array([2.0]))
        if single_terminated:
            break
    assert reasons[0] == reasons[2] == single_info["termination_reason"] != ""


def test_small_batches_step_on_one_thread_large_ones_on_numba_threads():
    from softrigid.envs.vector_env import MIN_THREADED_BATCH

    for num_envs, threaded in ((MIN_THREADED_BATCH - 1, False), (MIN_THREADED_BATCH, True)):
        venv = gym.make_vec(
            "softrigid/Finger-v0", num_envs=num_envs, vectorization_mode="vector_entry_point"
        )
        assert venv.unwrapped.simulation._step.parallel is threaded
