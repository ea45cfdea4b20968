"""Cross-cutting: bad input to the simulated envs, one table per surface: each row gives the input, the error type
and a fragment of the message (what was wrong, what is accepted). Nothing is changed by a refused
call."""

from __future__ import annotations

import warnings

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
    # the class of probe 5 row 10 (policies): ragged rows got numpy's "inhomogeneous shape"
    ([[1, 2], [3]], r"is not an array of numbers \(its rows differ in length\); expected 2 torq"),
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
    ([[0.0, 0.0]] * (N - 1) + [[0.0]], r"rows differ in length\); expected 2 torque\(s\)"),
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
        ({"num_envs": 0}, r"num_envs=0: expected an integer from 1 to 1,048,576"),
        ({"num_envs": 10**12}, r"num_envs=1000000000000: expected an integer from 1 to 1,048,576"),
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


# issue 20 (probe 1 A9): a target of 1e9 rad was accepted (a steady-state error of 1e9, a return
# of -5e19); angles of starts and targets now lie within half a turn of 0, rates within 100 rad/s
PI = r"expected angles in \[-3.142, 3.142\] rad"
OUT_OF_RANGE_STARTS = [
    ("softrigid/Finger-v0", {"target": (1e9, 0.0)}, None, r"target=\[1000000000.0, 0.0\]: " + PI),
    ("softrigid/Finger-v0", {"target": (0.0, -3.2)}, None, r"target=\[0.0, -3.2\]: " + PI),
    ("softrigid/Flipper-v0", {"task": "track", "target": 4.0}, None, r"target=\[4.0\]: " + PI),
    ("softrigid/Testbed-v0", {"target": 1e9}, None, r"target=\[1000000000.0\]: " + PI),
    ("softrigid/Finger-v0", {"start": (7.0, 0.0, 0.0)}, None, r"start=\[7.0, 0.0, 0.0\]: " + PI),
    (
        "softrigid/Finger-v0",
        {"target_range": ((-1e9, -1.0), (0.0, 1.0))},
        None,
        r"target_range low=\[-1000000000.0, -1.0\]: " + PI,
    ),
    (
        "softrigid/Flipper-v0",
        {"target_range": (0.0, 10.0)},
        None,
        r"target_range high=\[10.0\]: " + PI,
    ),
    ("softrigid/Finger-v0", {"start_noise": (7.0, 0.1)}, None, r"start_noise=\(7.0, 0.1\): "),
    ("softrigid/Finger-v0", {"start_noise": (0.1, 1e6)}, None, r"rate <= 100 rad/s"),
    (
        "softrigid/Finger-v0",
        {},
        {"target": [1e9, 0.0]},
        r"options\[.target.\]=\[1000000000.0, 0.0\]: " + PI,
    ),
    ("softrigid/Flipper-v0", {}, {"q": [0, 0, 0, 0, 0, 9]}, r"options\['q'\]=.*: " + PI),
    ("softrigid/Testbed-v0", {}, {"qd": [1e6, 0]}, r"options\['qd'\]=.* in \[-100, 100\] rad/s"),
]


@pytest.mark.parametrize(("env_id", "kwargs", "options", "message"), OUT_OF_RANGE_STARTS)
def test_starts_and_targets_outside_half_a_turn_are_refused(env_id, kwargs, options, message):
    with pytest.raises(ValueError, match=message):
        env = gym.make(env_id, **kwargs)
        env.reset(seed=0, options=options)


def test_the_paper_defaults_and_random_targets_stay_accepted():
    """The bound is no narrower than what the envs draw: random starts and targets, the edges."""
    for env_id in ("softrigid/Finger-v0", "softrigid/Flipper-v0", "softrigid/Testbed-v0"):
        env = gym.make(env_id, random_target=True, random_start=True)
        for seed in range(5):
            env.reset(seed=seed)
    env = gym.make("softrigid/Finger-v0", target=(-np.pi, np.pi))
    assert env.reset(seed=0, options={"q": [np.pi, 0.0, 0.0]})[0][0] == np.pi


# issue 20 (probe 1 D6): model={'link_mass': 1e300} reached the dynamics (numpy overflow warnings,
# then an equilibrium error blaming the target); every field has a plausible range, named
PARAMETER_BOUNDS = [
    ("link_mass", 1e300, r"link_mass=1e\+300 is invalid: .* plausible range from 1e-06 to 1000 kg"),
    ("link_mass", 1e-9, r"from 1e-06 to 1000 kg"),
    ("link_length", 1e-300, r"link_length=1e-300 .* from 0.001 to 10 m"),
    ("link_length", 1e6, r"from 0.001 to 10 m"),
    ("link_com", 100.0, r"link_com=100.0 .* from 0 to 10 m"),
    ("link_inertia", 1e-300, r"link_inertia=1e-300 .* from 1e-14 to 10000 kg m\^2"),
    ("joint_stiffness", 1e12, r"joint_stiffness=1000000000000.0 .* from 0 to 1e\+09 N m/rad"),
    ("coupling_stiffness", 1e10, r"coupling_stiffness=10000000000.0 .* from 0 to 1e\+09 N m/rad"),
    ("damping", 1e9, r"damping=1000000000.0 .* from 0 to 1e\+06 N m s/rad"),
    ("damping", np.eye(3) * 1e7, r"damping=\[\[10000000.0, 0.0, 0.0\], .* eigenvalues <= 1e\+06"),
    ("torque_limit", 1e300, r"torque_limit=1e\+300 .* from 1e-06 to 10000 N m"),
    ("gravity", 1e5, r"gravity=100000.0 .* from 0 to 100 m/s\^2"),
    ("dt", 1e-300, r"dt=1e-300 .* from 1e-05 to 1 s"),
    ("dt", 10.0, r"dt=10.0 .* from 1e-05 to 1 s"),
    (
        "substeps",
        10**9,
        r"substeps=1000000000 is invalid: expected an integer >= 1 and in the plausible range from 1 to 10000",
    ),
    ("joint_rest", 10.0, r"joint_rest=10.0 .* from -3.14159 to 3.14159 rad"),
]


@pytest.mark.parametrize(("field", "value", "message"), PARAMETER_BOUNDS)
def test_robot_parameters_outside_their_plausible_range_are_named(field, value, message):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy overflow on the way
        with pytest.raises(ValueError, match=message):
            gym.make("softrigid/Finger-v0", model={field: value})


TESTBED_BOUNDS = [
    ("rotor_inertia", 5.0, r"rotor_inertia=5.0 .* from 0 to 1 kg m\^2"),
    ("wall_angle", 10.0, r"wall_angle=10.0 .* from -3.14159 to 3.14159 rad"),
    ("contact_stiffness", 1e12, r"contact_stiffness=1000000000000.0 .* from 0.001 to 1e\+09 N/m"),
    ("contact_damping", 1e9, r"contact_damping=1000000000.0 .* from 0 to 1e\+06 N s/m"),
]


@pytest.mark.parametrize(("field", "value", "message"), TESTBED_BOUNDS)
def test_testbed_parameters_outside_their_plausible_range_are_named(field, value, message):
    with pytest.raises(ValueError, match=message):
        gym.make("softrigid/TestbedForce-v0", model={field: value})


def test_the_bounds_hold_every_robot_default_and_the_stiff_coupling_certify_answers_for():
    from softrigid.envs.robot_params import FingerParams, FlipperParams, TestbedParams

    for cls in (FingerParams, FlipperParams, TestbedParams):
        cls()
    FingerParams(coupling_stiffness=1e9, link_mass=1e3, dt=1.0, substeps=10_000)
    with pytest.raises(ValueError, match=r"ray_angles=\(0.0, 0.0, 4.0\)"):
        FlipperParams(ray_angles=(0.0, 0.0, 4.0))


# issue 20 (probe 1 D1): Gymnasium 1.4's PassiveEnvChecker marks its first reset checked before
# the env runs it, so a refused first reset broke every later step with a TypeError from
# gymnasium/utils/passive_env_checker.py and no word why. The env cannot reach its wrapper: the
# refusal now says so, and the documented workaround (disable_env_checker=True) works.
FIRST_RESETS = [
    ({"seed": 0, "options": {"bogus": 1}}, r"reset options 'bogus' are not understood"),
    ({"seed": 1.7}, r"seed=1.7 is not an integer; expected an integer >= 0"),
    ({"seed": 0, "options": {"target": [9.0, 0.0]}}, r"options\['target'\]=\[9.0, 0.0\]"),
]


@pytest.mark.parametrize(("kwargs", "message"), FIRST_RESETS)
def test_a_refused_first_reset_says_what_the_env_checker_does_next(kwargs, message):
    from softrigid.envs.single_env import FIRST_RESET_NOTE

    env = gym.make("softrigid/Finger-v0")
    with pytest.raises(ValueError, match=message) as err:
        env.reset(**kwargs)
    assert str(err.value).endswith(FIRST_RESET_NOTE)
    env.reset(seed=0)
    # Gymnasium's own failure, as the note says (if an upgrade fixes it, drop the note)
    with pytest.raises(TypeError, match="cannot unpack non-iterable NoneType"):
        env.step(np.zeros(2))
    # the workaround: without the checker the same sequence runs
    env = gym.make("softrigid/Finger-v0", disable_env_checker=True)
    with pytest.raises(ValueError, match=message):
        env.reset(**kwargs)
    env.reset(seed=0)
    assert env.step(np.zeros(2))[0].shape == (8,)


def test_a_refused_later_reset_leaves_the_checked_env_usable_and_says_nothing_more():
    env = gym.make("softrigid/Finger-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError) as err:
        env.reset(seed=0, options={"bogus": 1})
    assert "first reset" not in str(err.value)
    env.reset(seed=0)
    assert env.step(np.zeros(2))[0].shape == (8,)
    # an env not made by gym.make has no checker around it: no note either
    with pytest.raises(ValueError) as err:
        softrigid.envs.FingerEnv().reset(seed=0, options={"bogus": 1})
    assert "first reset" not in str(err.value)


# issue 20, fresh probe: True was read as 1 rad in every start and target option ("a bool is never
# a number"), as it was as 1 kg in the model's fields
BOOL_OPTIONS = [
    ({"target": np.array([True, False])}, None, r"target=array\(\[ True, False\]\): expected 2"),
    ({"start": [True, False, False]}, None, r"start=\[True, False, False\]: expected 3 finite"),
    ({"start_noise": (True, True)}, None, r"start_noise=\(True, True\): expected \(angle"),
    ({"target_range": ((False, False), (True, True))}, None, r"target_range=.*expected \(low"),
    ({}, {"target": [True, False]}, r"options\['target'\]=\[True, False\]: expected 2 finite"),
    ({}, {"q": [True, False, False]}, r"options\['q'\]=\[True, False, False\]"),
    ({}, {"qd": [True, 0, 0]}, r"options\['qd'\]=\[True, 0, 0\]"),
]


@pytest.mark.parametrize(("kwargs", "options", "message"), BOOL_OPTIONS)
def test_a_bool_is_not_an_angle(kwargs, options, message):
    with pytest.raises(ValueError, match=message):
        env = gym.make("softrigid/Finger-v0", **kwargs)
        env.reset(seed=0, options=options)


# issue 20, fresh probe: a reset refused on its q installed its disturbance option first, and
# every later episode ran with that disturbance
def _refusal_leaves_no_trace(env_id: str, vector: bool, steps: int) -> tuple:
    """(a run of ``steps`` zero-torque steps from seed 3 as a function, that run on a fresh env,
    an env reset once): a refused reset must leave the next run equal to the fresh one."""
    make = (
        (lambda: gym.make_vec(env_id, num_envs=2))
        if vector
        else (lambda: gym.make(env_id, disable_env_checker=True))
    )
    probe = make()
    m = probe.action_space.shape[-1]
    action = np.zeros((2, m)) if vector else np.zeros(m)

    def run(env):
        env.reset(seed=3)
        return [env.step(action)[0] for _ in range(steps)][-1]

    env = make()
    env.reset(seed=0)
    return run, run(probe), env


@pytest.mark.parametrize("vector", [False, True], ids=["single", "vector"])
def test_a_refused_reset_changes_nothing(vector):
    pulse = {"joint": 0, "start": 0.0, "duration": 5.0, "torque": 5.0}
    run, clean, env = _refusal_leaves_no_trace("softrigid/Finger-v0", vector, 5)
    for bad in ({"q": [9.0, 0.0, 0.0]}, {"random_start": 1}, {"target": [0.0, 4.0]}):
        with pytest.raises(ValueError):
            env.reset(seed=7, options={"disturbance": pulse, **bad})
    np.testing.assert_array_equal(run(env), clean)


# issue 20, fresh probe: a tracking reference(t) of the wrong size failed in numpy's words
# ("cannot reshape array of size 2 into shape (1,)"), one of 1e9 rad was tracked
REFERENCES = [
    (lambda t: [1.0, 2.0], r"reference\(t=0\) returned \[1.0, 2.0\]: expected 1 finite angle"),
    (lambda t: 1e9, r"reference\(t=0\) returned 1000000000.0: expected 1 finite angle\(s\) in"),
    (lambda t: np.nan, r"reference\(t=0\) returned nan"),
    (lambda t: "up", r"reference\(t=0\) returned 'up'"),
    (lambda t: True, r"reference\(t=0\) returned True"),
]


@pytest.mark.parametrize(("reference", "message"), REFERENCES)
def test_a_tracking_reference_is_checked_where_it_is_read(reference, message):
    with pytest.raises(ValueError, match=message):  # at construction: the default target's t = 0
        env = gym.make("softrigid/Flipper-v0", task="track", reference=reference)
        env.reset(seed=0)
        env.step(np.zeros(1))


# issue 20, fresh probe: silently wrong (S1: link 2 held at 1e9 rad; S2: F_d = 1e9 N accepted with
# NaN equilibria in info; S3: a reward weight of 1e300 gave returns of -7.8e300) or blamed on an
# input never given (M1: "give q_u0 inside it")
FRESH_CONSTRUCTION = [
    (
        "softrigid/Testbed-v0",
        {"clamp": 1e9},
        r"clamp=1000000000.0 is out of range; expected None or the angle \(rad\) to hold link 2 "
        r"at, in \[-3.142, 3.142\]",
    ),
    ("softrigid/Testbed-v0", {"clamp": -4.0}, r"clamp=-4.0 is out of range"),
    (
        "softrigid/TestbedForce-v0",
        {"random_target": True, "target_range": (0, 1e9)},
        r"target_range=\(0, 1000000000.0\): its high end F_d=1e\+09 N: no pose presses the wall",
    ),
    (
        "softrigid/Finger-v0",
        {"reward_weights": {"error": 1e300}},
        r"reward_weights\['error'\]=1e\+300 is out of range; expected a finite number >= 0 and "
        r"<= 1e\+06",
    ),
    (
        "softrigid/Finger-v0",
        {"reward_weights": {"error": 1.0, "torque": 1e300}},
        r"reward_weights\['torque'\]=1e\+300 is out of range",
    ),
    (
        "softrigid/Finger-v0",
        {"coupling": "neo_hookean", "target": (0, 3.0)},
        r"target qbar_a=\[0.0, 3.0\] puts the coupling deltas at \[3.0\] rad from the rest pose "
        r"\(unactuated joints at \[0.0\] rad\), outside the coupling model's valid range "
        r"\(\[-1.5708\], \[1.5708\]\) rad; choose a target nearer the rest pose",
    ),
]


# probe 4 (low): a physics step RK4 cannot resolve diverged on the first step ("reduce dt or
# raise substeps" only then); now refused at construction with the substeps and dt that do
FRESH_CONSTRUCTION += [
    (
        "softrigid/Finger-v0",
        {"model": {"dt": 1.0}},
        r"FingerParams.dt=1 s with substeps=10 is a physics step of 0.1 s, too long for this "
        r"robot: its fastest mode at the rest pose \(120.9 1/s.*grows by 657 per RK4 step.*give "
        r"substeps >= 44 \(at most 10000\) or dt <= 0.23 s",
    ),
    (
        "softrigid/Finger-v0",
        {"model": {"dt": 1.0, "substeps": 1, "joint_stiffness": 500.0}},
        r"FingerParams.dt=1 s with substeps=1 .*give substeps >= 124",
    ),
    (
        "softrigid/TestbedForce-v0",
        {"model": {"dt": 0.05}},
        r"TestbedParams.dt=0.05 s with substeps=10 .*\(688.1 1/s, the couplings, joint springs and "
        r"walls",
    ),
]


@pytest.mark.parametrize(("env_id", "kwargs", "message"), FRESH_CONSTRUCTION)
def test_fresh_probe_construction(env_id, kwargs, message):
    with pytest.raises(ValueError, match=message) as err:
        gym.make(env_id, **kwargs)
    assert "q_u0" not in str(err.value)


@pytest.mark.parametrize("vector", [False, True], ids=["single", "vector"])
def test_a_force_target_no_pose_presses_with_is_refused_at_reset_and_changes_nothing(vector):
    run, clean, env = _refusal_leaves_no_trace("softrigid/TestbedForce-v0", vector, 3)
    with pytest.raises(ValueError, match=r"options\['target'\]=\[1000000000.0\]: no pose presses"):
        env.reset(seed=7, options={"target": [1e9]})
    np.testing.assert_array_equal(run(env), clean)


def test_valid_clamps_weights_and_force_ranges_stay_accepted():
    env = gym.make("softrigid/Testbed-v0", clamp=-3.0, reward_weights={"error": 1e6})
    obs, _ = env.reset(seed=0)
    assert obs[1] == -3.0
    env = gym.make("softrigid/TestbedForce-v0", random_target=True, target_range=(0.0, 1.5))
    for seed in range(3):
        info = env.reset(seed=seed)[1]
        assert np.isfinite(info["q_a_eq"]).all() and np.isfinite(info["q_u_eq"]).all()
    info = env.reset(seed=0, options={"target": [2.0]})[1]
    assert np.isfinite(info["q_a_eq"]).all()


@pytest.mark.parametrize("seed", [np.int64(3), np.uint8(3), np.int32(3)])
def test_a_numpy_integer_seed_is_a_seed_on_the_single_env_as_on_the_vector_env(seed):
    """Issue 20, probe 4 row 19: reset(seed=np.int64(3)) got Gymnasium's "Seed must be a python
    integer" while the vector env took it."""
    env = gym.make("softrigid/Finger-v0")
    obs, _ = env.reset(seed=seed)
    np.testing.assert_array_equal(obs, env.reset(seed=3)[0])


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        ("softrigid/Finger-v0", {"model": {"dt": 0.2}}),  # h |lambda| = 2.4, inside RK4's region
        ("softrigid/Finger-v0", {"model": {"dt": 1.0, "substeps": 44}}),  # what the refusal says
        ("softrigid/TestbedForce-v0", {"model": {"dt": 0.05, "substeps": 13}}),
        ("softrigid/Testbed-v0", {"clamp": 0.3, "model": {"dt": 0.05}}),  # link 2 held: no mode
        (
            "softrigid/Testbed-v0",
            {"model": {"coupling_stiffness": 1e-6, "dt": 0.05, "substeps": 1}},
        ),
    ],
)
def test_a_physics_step_inside_rk4s_region_is_accepted_and_stays_finite(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    for _ in range(20):
        obs, _, terminated, _, info = env.step(env.action_space.sample() * 0)
        assert not terminated, info.get("termination_reason")
    assert np.all(np.isfinite(obs))
