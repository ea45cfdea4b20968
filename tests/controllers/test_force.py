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
from softrigid.controllers.policy import Policy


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
            r"contact_radius=0.0 is out of range; expected a finite number >= 0.0001 and <= 10",
        ),
        # probe 4 (low): the API took what the command line and the robot parameters refuse
        ({"contact_radius": 1e9}, r"contact_radius=1000000000.0 is out of range.*<= 10"),
        (
            {"K_P": 1e300},
            r"K_P=1e\+300 is out of range; expected a finite number >= 0 and <= 1e\+09",
        ),
        ({"K_I": 1e300}, r"K_I=1e\+300 is out of range.*<= 1e\+09"),
        ({"K_D": 2e9}, r"K_D=2000000000.0 is out of range.*<= 1e\+09"),
        ({"integral_limit": 1e300}, r"integral_limit=1e\+300 is out of range.*<= 1e\+09"),
        ({"contact_radius": np.bool_(True)}, r"contact_radius=.*True.* is not a number"),
        (
            {"calibration": (0.0, 0.1)},
            r"calibration gain=0.0 is out of range; expected a finite number >= 0.001",
        ),
        ({"calibration": (-1.5, 0.0)}, r"calibration gain=-1.5 is out of range"),
        ({"calibration": (float("nan"), 0.0)}, r"calibration gain=nan is not finite"),
        ({"calibration": (1.0, float("inf"))}, r"calibration offset=inf is not finite"),
        ({"calibration": (True, 0.0)}, r"calibration gain=True is not a number"),
        ({"calibration": ("1.2", 0.0)}, r"calibration gain='1.2' is not a number"),
        ({"calibration": (1.2,)}, r"calibration=\(1.2,\) is not a \(gain, offset\) pair"),
        ({"calibration": [1.2, 0.0, 0.1]}, r"is not a \(gain, offset\) pair; expected two"),
        ({"calibration": "1.2,0"}, r"calibration='1.2,0' is not a \(gain, offset\) pair"),
        ({"calibration": {"gain": 1.2}}, r"is not a \(gain, offset\) pair"),
        # probe 4 row 5: a gain or an offset beyond plausibility (a unit or typing slip)
        ({"calibration": (1e300, 0.0)}, r"calibration gain=1e\+300 is out of range.*<= 1000"),
        ({"calibration": (1e-300, 0.0)}, r"calibration gain=1e-300 is out of range.*>= 0.001"),
        ({"calibration": (1.0, 1e300)}, r"calibration offset=1e\+300 is out of range.*<= 100"),
        ({"calibration": (1.0, -1e300)}, r"calibration offset=-1e\+300 is out of range"),
        # probe 4 row 6: a flag written as a string is refused, not taken as truthy
        ({"clip": "False"}, r"clip='False' is not a bool; expected True or False"),
        ({"clip": "no"}, r"clip='no' is not a bool"),
        ({"clip": 1}, r"clip=1 is not a bool"),
    ],
)
def test_force_pid_refuses_bad_gains_by_name(kwargs, message):
    """Issue 20: the force PID's gains and radius checked like every other number (by name)."""
    env = gym.make("softrigid/TestbedForce-v0")
    with pytest.raises(ValueError, match=message):
        SensorlessForcePID.for_env(env, **kwargs)


def test_force_pid_keeps_valid_calibrations_and_clip_flags():
    """Probe 4 rows 5-6: the bounds' ends, the paper's calibration and NumPy bools still accepted;
    clip=False still lets a large command through."""
    env = gym.make("softrigid/TestbedForce-v0")
    for calibration in [(1e-3, -100.0), (1e3, 100.0), (1.79, -0.46)]:
        assert SensorlessForcePID.for_env(env, calibration=calibration).calibration == calibration
    obs, _ = env.reset(seed=0)
    clipped = SensorlessForcePID.for_env(env, K_P=1e3, clip=np.bool_(True))
    free = SensorlessForcePID.for_env(env, K_P=1e3, clip=False)
    assert clipped.clip is True and free.clip is False
    assert abs(free(obs)[0]) > abs(clipped(obs)[0])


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


# --------------------------------------------------------------------------------- calibration
def _twin(F: float, steps: int = 300):
    """The twin reproduce's force part calibrates on (neo-Hookean silicone, the testbed's
    effects), ``steps`` control steps at ``F_d = F`` N."""
    return gym.make(
        "softrigid/TestbedForce-v0",
        coupling="neo_hookean",
        effects="testbed",
        target=F,
        max_episode_steps=steps,
    )


class _ScaledModelShiftedGoal(Policy):
    """How reproduce calibrated before ``calibration=`` (its ``CalibratedForcePID``, kept here as
    the reference): the linear model with its coupling and link-2 spring scaled by ``gain`` (which
    scales ``F_k`` by ``gain`` without gravity), ``offset`` taken off the observed ``F_d``."""

    def __init__(self, env, gains, gain: float, offset: float) -> None:
        p = env.unwrapped.params
        scaled = {
            "coupling_stiffness": float(np.ravel(p.coupling_stiffness)[0]) * gain,
            "joint_stiffness": [p.joint_stiffness[0], p.joint_stiffness[1] * gain],
        }
        self.inner = SensorlessForcePID.for_env(env, **gains, coupling="linear", model=scaled)
        self.offset, self.obs_dim = offset, self.inner.obs_dim
        self.last_force_estimate = None

    def _act(self, obs):
        shifted = obs.copy()
        shifted[:, 2 * self.inner.layout.n] -= self.offset  # the goal's column in [q, q', F_d]
        tau = self.inner._act(shifted)
        self.last_force_estimate = self.inner.last_force_estimate + self.offset
        return tau

    def _reset_rows(self, rows, batch_size):
        self.inner._reset_rows(rows, batch_size)


def test_calibrated_controller_equals_the_old_reproduce_wrapper():
    """``calibration=(gain, offset)`` gives the numbers reproduce's ``CalibratedForcePID`` gave
    (the linear model with its coupling and link-2 spring scaled by ``gain``, ``offset`` taken off
    the observed ``F_d``) on the same episode of the twin, to rounding (checked against that
    wrapper itself before it was deleted, commit 1c762d9)."""
    from softrigid.experiments.evaluate import policy_gains

    gains = policy_gains("force-pid", "softrigid/TestbedForce-v0")
    gain, offset = 1.79, -0.46  # the full run's calibration
    for F in (0.5, 2.0):
        env = _twin(F)
        old = _ScaledModelShiftedGoal(env, gains, gain, offset)
        new = SensorlessForcePID.for_env(
            env, **gains, coupling="linear", calibration=(gain, offset)
        )
        a, _ = run_episode(env, old)
        b, metrics = run_episode(env, new)
        np.testing.assert_array_equal(a.q, b.q)  # the twin quantizes: equal bit for bit here
        np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.force_estimate, b.force_estimate, rtol=1e-12, atol=1e-12)
        assert np.isfinite(metrics["force_error_rel"])


def test_calibration_corrects_a_model_off_by_a_gain():
    """The linear model at half the plant's stiffness (coupling and link-2 spring) estimates half
    the force; ``calibration=(2, 0)`` makes it the plant's model: the force is exact, as with the
    plant's own model, where uncalibrated it presses twice as hard."""
    env = gym.make("softrigid/TestbedForce-v0", coupling="linear", target=1.0)
    half = {"coupling_stiffness": 0.125, "joint_stiffness": [0.05, 0.025]}
    exact = SensorlessForcePID.for_env(env)
    raw = SensorlessForcePID.for_env(env, model=half)
    calibrated = SensorlessForcePID.for_env(env, model=half, calibration=(2.0, 0.0))
    obs, _ = env.reset(seed=0)
    q = env.unwrapped.state[0][None] + np.array([[0.3, 0.1]])
    np.testing.assert_allclose(calibrated.force_estimate(q), 2 * raw.force_estimate(q))
    np.testing.assert_allclose(calibrated.force_estimate(q), exact.force_estimate(q))
    F_d = np.array([1.0])
    np.testing.assert_allclose(calibrated.holding_torque(F_d, q), exact.holding_torque(F_d, q))
    _, m_exact = run_episode(env, exact)
    _, m_raw = run_episode(env, raw)
    traj, m_cal = run_episode(env, calibrated)
    assert m_exact["force_error_rel"] < 1e-6 and m_cal["force_error_rel"] < 1e-6
    assert m_raw["force_error_rel"] == pytest.approx(1.0, abs=0.05)  # 2 N for 1 N
    assert m_cal["force_estimate_error_rel"] < 1e-6  # the calibrated estimate is the force


def test_calibration_offset_is_taken_off_the_estimate():
    """``F_k,cal = F_k + offset``: with the plant's own model and an offset of +0.2 N the
    controller holds ``F_k,cal = F_d``, so the true force settles 0.2 N below ``F_d``."""
    env = gym.make("softrigid/TestbedForce-v0", coupling="neo_hookean", target=1.0)
    policy = SensorlessForcePID.for_env(env, calibration=(1.0, 0.2))
    traj, metrics = run_episode(env, policy)
    assert np.mean(traj.contact_force[-100:]) == pytest.approx(0.8, abs=1e-3)
    assert np.mean(traj.force_estimate[-101:-1]) == pytest.approx(1.0, abs=1e-3)  # [-1]: NaN
    assert metrics["force_error_rel"] == pytest.approx(0.2, abs=1e-3)
    assert policy.calibration == (1.0, 0.2)
    assert SensorlessForcePID.for_env(env).calibration is None
