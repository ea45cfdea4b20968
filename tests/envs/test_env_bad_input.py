"""Bad input to the simulated envs, one table per surface: each row gives the input, the error type
and a fragment of the message (what was wrong, what is accepted). Nothing is changed by a refused
call."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import softrigid.envs  # noqa: F401

CONSTRUCTION = [
    ("softrigid/Finger-v0", {"model": {"link_mass": "0.1"}}, ValueError, r"link_mass='0.1'"),
    ("softrigid/Finger-v0", {"model": {"damping": ["0.5", 1, 1]}}, ValueError, r"damping="),
    ("softrigid/Finger-v0", {"model": {"dt": "0.01"}}, ValueError, r"dt='0.01'"),
    (
        "softrigid/Finger-v0",
        {"random_start": "no"},
        ValueError,
        r"random_start='no': expected True or False",
    ),
    (
        "softrigid/Finger-v0",
        {"random_target": 1},
        ValueError,
        r"random_target=1: expected True or False",
    ),
    ("softrigid/Finger-v0", {"start": [0.0, np.nan, 0.0]}, ValueError, r"start=.*3 finite"),
    ("softrigid/Finger-v0", {"start": "zero"}, ValueError, r"start='zero'"),
    ("softrigid/Finger-v0", {"target": "far"}, ValueError, r"target='far': expected 2 finite"),
    ("softrigid/Finger-v0", {"target_range": ((0, 0), (-1, -1))}, ValueError, r"low <= high"),
    ("softrigid/Finger-v0", {"target_range": 3}, ValueError, r"target_range=3"),
    ("softrigid/Finger-v0", {"start_noise": "big"}, ValueError, r"start_noise='big'"),
    ("softrigid/Finger-v0", {"reward_weights": [1, 2]}, TypeError, r"reward_weights=\[1, 2\]"),
    ("softrigid/Finger-v0", {"reward_weights": {"error": True}}, ValueError, r"number >= 0"),
    ("softrigid/Finger-v0", {"reward_weights": {"torque": -1}}, ValueError, r"torque'\]=-1"),
    ("softrigid/Finger-v0", {"clamp": 0.1}, TypeError, r"'clamp'; accepted"),
    ("softrigid/Testbed-v0", {"clamp": True}, ValueError, r"clamp=True"),
    ("softrigid/Testbed-v0", {"clamp": np.nan}, ValueError, r"clamp=nan"),
    ("softrigid/Flipper-v0", {"task": "track", "frequency": 0}, ValueError, r"frequency=0"),
    ("softrigid/Flipper-v0", {"frequency": 1.0}, ValueError, r"frequency= is for task='track'"),
    ("softrigid/Flipper-v0", {"task": "track", "reference": 3}, TypeError, r"reference=3"),
    ("softrigid/TestbedForce-v0", {"coupling": "rejection", "target": 50.0}, ValueError, r"F_d=50"),
    # issue 20's probe: True was used as 1 kg / 1 N m
    (
        "softrigid/Finger-v0",
        {"model": {"link_mass": True}},
        ValueError,
        r"link_mass=True is invalid",
    ),
    ("softrigid/Testbed-v0", {"model": {"torque_limit": True}}, ValueError, r"torque_limit=True"),
    ("softrigid/Flipper-v0", {"model": {"link_length": [0.5, True]}}, ValueError, r"link_length="),
    (
        "softrigid/TestbedForce-v0",
        {"model": {"link_mass": np.bool_(True)}},
        ValueError,
        r"link_mass=",
    ),
]


@pytest.mark.parametrize(("env_id", "kwargs", "error", "message"), CONSTRUCTION)
def test_construction(env_id, kwargs, error, message):
    with pytest.raises(error, match=message):
        gym.make(env_id, **kwargs)


STEP = [
    (np.array([[0.1], [0.2]]), r"shape \(2, 1\); expected 2 torque"),
    (np.array([0.1, 0.2, 0.3]), r"shape \(3,\)"),
    (np.array([0.1 + 1j, 0.0]), r"dtype complex128; expected real"),
    ("go", r"dtype <U2"),
    (np.array([np.nan, 0.0]), r"not finite"),
    (np.array([0.0, np.inf]), r"not finite"),
    (0.5, r"shape \(\)"),
    # issue 20: a bool action was read as a torque of 1 N m
    (np.array([True, False]), r"dtype bool; expected real"),
    ([False, True], r"dtype bool"),
]


@pytest.mark.parametrize(("action", "message"), STEP, ids=[m for _, m in STEP])
def test_single_env_step(action, message):
    env = gym.make("softrigid/Finger-v0").unwrapped
    env.reset(seed=0)
    before = env.state
    with pytest.raises(ValueError, match=message):
        env.step(action)
    np.testing.assert_array_equal(env.state[0], before[0])
    np.testing.assert_array_equal(env.state[1], before[1])


RESET = [
    ({"random_start": "yes"}, ValueError, r"random_start='yes'"),
    ({"q": [0.0, 0.0]}, ValueError, r"options\['q'\]"),
    ({"qd": "still"}, ValueError, r"options\['qd'\]"),
    ({"target": [np.inf, 0.0]}, ValueError, r"options\['target'\]"),
    ({"seed": 3}, ValueError, r"'seed' are not understood; accepted: q, qd"),
    ("random", TypeError, r"options='random': expected None or a dict"),
]


@pytest.mark.parametrize(("options", "error", "message"), RESET)
def test_reset_options(options, error, message):
    env = gym.make("softrigid/Finger-v0").unwrapped
    with pytest.raises(error, match=message):
        env.reset(seed=0, options=options)


N = 4
VECTOR_STEP = [
    (np.zeros((2, N)), r"shape \(2, 4\); expected 2 torque\(s\) in N m per env, shape \(4, 2\)"),
    (np.zeros(2 * N), r"shape \(8,\)"),
    (np.zeros((N, 2, 1)), r"shape \(4, 2, 1\)"),
    (np.zeros((N, 2), dtype=complex), r"dtype complex128"),
]


@pytest.mark.parametrize(("actions", "message"), VECTOR_STEP, ids=[m[:20] for _, m in VECTOR_STEP])
def test_vector_env_step(actions, message):
    venv = gym.make_vec("softrigid/Finger-v0", num_envs=N, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        venv.step(actions)
    np.testing.assert_array_equal(venv.unwrapped.simulation.observation(), obs)


def test_vector_env_step_takes_the_right_shape_in_the_right_rows():
    """(N, m) is the only accepted layout, so a row's torque reaches that row's copy."""
    venv = gym.make_vec("softrigid/Finger-v0", num_envs=N, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    actions = np.zeros((N, 2))
    actions[2] = [1.0, -1.0]
    _, _, _, _, info = venv.step(actions)
    np.testing.assert_array_equal(info["tau"], actions)


VECTOR_RESET = [
    ({"reset_mask": [True, False]}, r"reset_mask has shape \(2,\) .* shape \(4,\)"),
    ({"reset_mask": np.ones(N)}, r"dtype float64; expected a bool array"),
    ({"reset_mask": np.ones((N, 1), bool)}, r"shape \(4, 1\)"),
]

# issue 20: the vector env truncated seed=1.7 to 1 where the single env refuses it
VECTOR_SEEDS = [
    (1.7, r"seed=1.7 is not an integer"),
    (-1, r"seed=-1 is out of range"),
    ([0, 1, 2.5, 3], r"seed\[2\]=2.5 is not an integer"),
]


@pytest.mark.parametrize(("seed", "message"), VECTOR_SEEDS)
def test_vector_env_refuses_the_seeds_the_single_env_refuses(seed, message):
    venv = gym.make_vec("softrigid/Finger-v0", num_envs=N, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match=message):
        venv.reset(seed=seed)
    env = gym.make("softrigid/Finger-v0")
    if not isinstance(seed, list):
        with pytest.raises(Exception):  # Gymnasium's own refusal  # noqa: B017
            env.reset(seed=seed)
    venv.reset(seed=np.int64(3))  # a NumPy integer is an integer


@pytest.mark.parametrize(("options", "message"), VECTOR_RESET)
def test_vector_env_reset(options, message):
    venv = gym.make_vec("softrigid/Finger-v0", num_envs=N, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        venv.reset(options=options)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"num_envs": 0}, r"num_envs=0: expected an integer >= 1"),
        ({"num_envs": True}, r"num_envs=True"),
        ({"num_envs": 2, "max_episode_steps": True}, r"max_episode_steps=True"),
    ],
)
def test_vector_env_construction(kwargs, message):
    from softrigid.envs import FingerVectorEnv

    with pytest.raises(ValueError, match=message):
        FingerVectorEnv(**kwargs)


def test_parameter_files(tmp_path):
    """A BOM is accepted; a binary file, a missing one, bad TOML or JSON are named."""
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbfcoupling_stiffness = 3.0\n")
    assert gym.make("softrigid/Finger-v0", model=str(bom)).unwrapped.params.coupling_stiffness == (
        3.0,
    )
    binary = tmp_path / "fit.toml"
    binary.write_bytes(bytes(range(256)))
    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text("coupling_stiffness = \n")
    bad_json = tmp_path / "bad.json"
    bad_json.write_text("{'a': 1}")
    cases = [
        (binary, r"fit.toml' is not a text file \(byte 128 is not UTF-8\)"),
        (tmp_path / "missing.toml", r"missing.toml': cannot read the parameter file"),
        (bad_toml, r"bad.toml' is not a valid TOML file"),
        (bad_json, r"bad.json' is not a valid JSON file"),
    ]
    for path, message in cases:
        with pytest.raises(ValueError, match=message):
            gym.make("softrigid/Finger-v0", model=str(path))


# issue 20: TestbedForce-v0 accepted F_d < 0 on its push-only sensor and reported a pose for it
NEGATIVE_FORCE = [
    ({"target": -1.0}, None, r"target=\[-1.0\]: a desired force F_d < 0 N"),
    ({"target_range": (-1.0, 2.0)}, None, r"target_range low=\[-1.0\]: a desired force"),
    ({}, {"target": [-0.5]}, r"options\['target'\]=\[-0.5\]: a desired force F_d < 0 N"),
]


@pytest.mark.parametrize(("kwargs", "options", "message"), NEGATIVE_FORCE)
def test_force_task_refuses_a_negative_desired_force(kwargs, options, message):
    with pytest.raises(ValueError, match=message):
        env = gym.make("softrigid/TestbedForce-v0", **kwargs)
        env.reset(seed=0, options=options)
    env = gym.make("softrigid/TestbedForce-v0", target=0.0)  # F_d = 0: no contact asked, accepted
    assert env.reset(seed=0)[0][-1] == 0.0
    gym.make("softrigid/Testbed-v0", target=-1.0).reset(seed=0)  # an angle may be negative


def test_a_parameter_file_that_is_not_toml_says_what_is_expected(tmp_path):
    """Issue 20's probe: model="x.csv" was parsed as TOML and called "not a valid csv file"."""
    f = tmp_path / "x.csv"
    f.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match=r"is not a valid TOML file .*expected a \.toml or \.json"):
        gym.make("softrigid/Testbed-v0", model=str(f))
