"""controllers/pd.py: the collocated PD regulator and tracker; each test reproduces a claim of the paper or guards a contract."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import softrigid.envs as se
from episodes import run_episode
from softrigid.controllers import (
    CollocatedPD,
)


@pytest.mark.parametrize("compensation", ["feedforward", "feedback"])
def test_finger_paper_result_compensated_pd_reaches_the_target(compensation):
    env = gym.make("softrigid/Finger-v0")  # the paper's parameters and reference (-1.1, 0.7)
    policy = CollocatedPD.for_env(env, K_P=1.0, K_D=0.5, compensation=compensation)
    traj, metrics = run_episode(env, policy)
    assert metrics["steady_state_error"] < 1e-4
    # Theorem 2: the unactuated joint ends at q_u,eq(qbar_a)
    q_u_eq = se.unactuated_equilibrium(env.unwrapped.model, np.array([-1.1, 0.7]))
    assert abs(traj.q[-1, 2] - q_u_eq[0]) < 1e-4


def test_finger_paper_result_uncompensated_pd_keeps_an_error_on_the_coupled_joint():
    env = gym.make("softrigid/Finger-v0")
    _, ff = run_episode(env, CollocatedPD.for_env(env, 1.0, 0.5, "feedforward"))
    _, none = run_episode(env, CollocatedPD.for_env(env, 1.0, 0.5, "none"))
    e1, e2 = none["steady_state_error_per_joint"]
    assert e2 > 0.1  # q_a,2 is coupled to q_u: a clear steady-state error (paper Fig. 3)
    assert e1 < 0.01 * e2  # q_a,1 is not coupled: much smaller
    assert none["steady_state_error"] > 1000 * ff["steady_state_error"]


@pytest.mark.parametrize("coupling", ["linear", "distance", "rejection", "neo_hookean"])
def test_feedforward_regulation_on_every_coupling_model(coupling):
    env = gym.make("softrigid/Finger-v0", coupling=coupling)
    _, metrics = run_episode(env, CollocatedPD.for_env(env, 1.0, 0.5, "feedforward"))
    assert metrics["steady_state_error"] < 1e-4


def test_testbed_disturbance_feedback_rejects_feedforward_is_pushed_off():
    """The paper's hardware regulation result, in simulation: a push on the unactuated link."""
    pulse = se.Pulse(joint=1, start=3.0, duration=3.0, torque=0.05)
    env = gym.make("softrigid/Testbed-v0", disturbance=[pulse])
    out = {}
    for compensation in ("feedforward", "feedback"):
        traj, _ = run_episode(env, CollocatedPD.for_env(env, 0.5, 0.02, compensation))
        err = np.abs(traj.q[:, 0] - traj.qbar_a[:, 0])
        t = traj.t
        out[compensation] = (
            err[(t > 5.0) & (t < 6.0)].max(),  # late in the pulse
            err[t > 9.0].max(),  # after it
            np.abs(traj.q[(t > 5.0) & (t < 6.0), 1] - traj.q[t < 3.0, 1][-1]).max(),  # link 2 moved
        )
    ff_during, ff_after, ff_push = out["feedforward"]
    fb_during, fb_after, fb_push = out["feedback"]
    assert ff_push > 0.05 and fb_push > 0.05  # the pulse really displaces link 2
    assert ff_during > 0.02  # feedforward is pushed off the target
    assert fb_during < 1e-3  # feedback holds it during the pulse
    assert fb_after < 1e-3 and ff_after < 5e-3  # both return afterwards


def test_flipper_regulation_reaches_the_target():
    env = gym.make("softrigid/Flipper-v0")
    _, metrics = run_episode(env, CollocatedPD.for_env(env, 2.0, 0.3, "feedforward"))
    assert metrics["steady_state_error"] < 1e-4
    _, none = run_episode(env, CollocatedPD.for_env(env, 2.0, 0.3, "none"))
    assert none["steady_state_error"] > 0.03


def test_flipper_tracking_compensated_beats_uncompensated():
    env = gym.make("softrigid/Flipper-v0", task="track")
    rms = {
        c: run_episode(env, CollocatedPD.for_env(env, 2.0, 0.3, c))[1]["rms_tracking_error"]
        for c in ("feedforward", "feedback", "none")
    }
    assert rms["feedback"] < 0.6 * rms["none"]  # measured: 0.088 vs 0.205
    assert rms["feedforward"] < 0.95 * rms["none"]  # measured: 0.177 vs 0.205


def test_tracking_with_a_callable_reference_equals_the_observed_reference():
    env = gym.make("softrigid/Flipper-v0", task="track")
    from_obs = CollocatedPD.for_env(env, 2.0, 0.3, "feedforward")
    from_fn = CollocatedPD.for_env(
        env, 2.0, 0.3, "feedforward", reference=lambda t: [0.5 * np.sin(np.pi * t)]
    )
    a, _ = run_episode(env, from_obs)
    b, _ = run_episode(env, from_fn)
    np.testing.assert_allclose(a.q, b.q, atol=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"K_P": -1.0}, r"K_P=-1.0 is invalid: expected .* positive definite"),
        ({"K_P": [1.0, 2.0, 3.0]}, r"K_P=\[1.0, 2.0, 3.0\] has 3 entries"),
        ({"K_D": [[1.0, 2.0], [0.0, 1.0]]}, r"K_D=.* symmetric"),
        ({"K_D": "high"}, r"K_D='high' is not numeric"),
        # issue 20: a number written as a string, or a bool, is not a gain
        ({"K_P": "1.0"}, r"K_P='1.0' is not numeric \(dtype <U3\)"),
        ({"K_P": ["1", "2"]}, r"K_P=\['1', '2'\] is not numeric"),
        ({"K_D": True}, r"K_D=True is not numeric \(dtype bool\)"),
        (
            {"compensation": "full"},
            r"compensation='full' is not one of feedforward, feedback, none, no_kau",
        ),
        # probe 4 (low): 1e300 was a bang-bang law; the command line refused it above 1e9
        (
            {"K_P": 1e300},
            r"K_P=1e\+300 is out of range \(largest eigenvalue 1e\+300\): expected .*, at most "
            r"1e\+09 \(a larger gain is a bang-bang law, not a PD\)",
        ),
        (
            {"K_D": [1.0, 2e9]},
            r"K_D=\[1.0, 2000000000.0\] is out of range \(largest eigenvalue 2e\+09",
        ),
        # probe 4 row 6: a flag written as a string was truthy (clipped as clip=True)
        ({"clip": "False"}, r"clip='False' is not a bool; expected True or False"),
        ({"clip": "no"}, r"clip='no' is not a bool"),
        ({"clip": None}, r"clip=None is not a bool"),
    ],
)
def test_bad_gains_fail_with_a_clear_message(kwargs, message):
    env = gym.make("softrigid/Finger-v0")
    args = {"K_P": 1.0, "K_D": 0.5} | kwargs
    with pytest.raises(ValueError, match=message):
        CollocatedPD.for_env(env, **args)


def test_the_largest_gain_is_one_bound_shared_with_the_command_line_and_the_check():
    """One MAX_GAIN (controllers.policy): the gains module re-exports it (the command line and
    the sweep read it there), and a gain at it is still a gain."""
    from softrigid.controllers import gains, policy

    assert gains.MAX_GAIN is policy.MAX_GAIN
    env = gym.make("softrigid/Finger-v0")
    assert CollocatedPD.for_env(env, K_P=policy.MAX_GAIN, K_D=0.5).K_P[0, 0] == 1e9


def test_clip_flag_takes_bools_and_numpy_bools():
    """Probe 4 row 6: True, False and a NumPy bool keep their meaning (False lets 1e3 gains through)."""
    env = gym.make("softrigid/Finger-v0")
    obs, _ = env.reset(seed=0)
    clipped = CollocatedPD.for_env(env, K_P=1e3, clip=np.bool_(True))
    free = CollocatedPD.for_env(env, K_P=1e3, clip=False)
    assert clipped.clip is True and free.clip is False
    assert np.max(np.abs(free(obs))) > np.max(np.abs(clipped(obs)))
    assert np.all(np.abs(clipped(obs)) <= clipped._limit + 1e-12)
