"""experiments/evaluate.py: the vectorized rollout and the batched regulator law it calls each step
(the same numbers as the sequential rollout and as the paper's formula, however the work is
arranged), the evaluation job, the default gains, and ``evaluate()`` called from Python."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import softrigid.envs  # noqa: F401  (registers the ids)
import yaml
from softrigid.controllers import CollocatedPD, Policy, SensorlessForcePID
from softrigid.envs.equilibrium import unactuated_equilibrium
from softrigid.experiments.evaluate import _BatchRecord, evaluate, rollout, rollout_vector
from softrigid.experiments.sweep.spec import EPISODE_METRICS
from tolerances import BATCHED, SAME_FORMULA

# DEFAULT_GAINS of softrigid.experiments.evaluate before it became config/gains.yml
GAINS_BEFORE = {
    "softrigid/Finger-v0": {"K_P": 1.0, "K_D": 0.5},
    "softrigid/Flipper-v0": {"K_P": 2.0, "K_D": 0.3},
    "softrigid/Testbed-v0": {"K_P": 0.5, "K_D": 0.02},
    "softrigid/TestbedHardware-v0": {"K_P": 0.5, "K_D": 0.02},
    "softrigid/TestbedForce-v0": {"K_P": 0.02, "K_I": 0.2, "K_D": 0.01},
}
FALLBACK_BEFORE = {"K_P": 1.0, "K_D": 0.5}

FIELDS = ("t", "q", "qd", "qbar_a", "tau", "reward", "contact_force", "force_estimate")


class _Push(Policy):
    """A torque growing with the first joint's angle: the neo-Hookean coupling leaves its valid
    range after a few steps, after different numbers of steps from different starts."""

    def _act(self, obs):
        return 0.5 + 0.3 * obs[:, :1]


def _assert_same_episodes(tseq, tvec):
    assert [len(t.t) for t in tseq] == [len(t.t) for t in tvec]
    for a, b in zip(tseq, tvec):
        assert a.termination_reason == b.termination_reason
        for name in FIELDS:
            x, y = getattr(a, name), getattr(b, name)
            assert (x is None) == (y is None), name
            if x is not None:
                assert x.shape == y.shape, name
                np.testing.assert_allclose(x, y, rtol=0, atol=BATCHED, err_msg=name)


@pytest.mark.parametrize(
    "env_id, make, kw",
    [
        (
            "softrigid/Finger-v0",
            lambda env: CollocatedPD.for_env(env, 1.0, 0.5, "feedforward"),
            {"random_target": True, "max_episode_steps": 30},
        ),
        (
            "softrigid/Flipper-v0",
            lambda env: CollocatedPD.for_env(env, 2.0, 0.3, "feedback"),
            {"task": "track", "max_episode_steps": 30},
        ),
        (
            "softrigid/TestbedForce-v0",
            SensorlessForcePID.for_env,
            {"random_target": True, "max_episode_steps": 30},
        ),
        (
            "softrigid/Testbed-v0",
            lambda env: _Push(),
            {
                "coupling": "neo_hookean",
                "model": {"coupling_stiffness": 1e-3, "dt": 0.05, "substeps": 1},
                "random_start": True,
                "max_episode_steps": 60,
            },
        ),
    ],
)
def test_rollout_vector_records_the_sequential_episodes(env_id, make, kw):
    env = gym.make(env_id, **kw)
    venv = gym.make_vec(env_id, 5, vectorization_mode="vector_entry_point", **kw)
    tvec = rollout_vector(venv, make(env), 3)
    tseq = [rollout(env, make(env), 3 + i) for i in range(5)]
    _assert_same_episodes(tseq, tvec)
    if env_id == "softrigid/Testbed-v0":  # episodes of different lengths, each terminated
        assert len({len(t.t) for t in tvec}) > 1 and all(t.termination_reason for t in tvec)


def test_batch_record_grows_past_its_capacity():
    B, m = 3, 2
    obs = np.arange(B * 8.0).reshape(B, 8)
    record = _BatchRecord(B, 2, obs, {"t": np.zeros(B)}, m)
    for k in range(1, 6):
        info = {"t": np.full(B, 0.1 * k), "tau": np.full((B, m), k)}
        record.write(k, obs + k, np.full(B, -k), info, np.full(B, 2.0 * k))
    assert record.obs.shape[1] >= 6
    np.testing.assert_array_equal(record.obs[:, :6], obs[:, None] + np.arange(6)[None, :, None])
    np.testing.assert_array_equal(record.t[1, :6], 0.1 * np.arange(6))
    np.testing.assert_array_equal(record.tau[2, :5, 0], np.arange(1, 6))
    np.testing.assert_array_equal(record.reward[0, :5], -np.arange(1, 6))
    np.testing.assert_array_equal(record.estimate[0, :5], 2.0 * np.arange(1, 6))


def _paper_law(policy, obs, qbar_a):
    """docs/collocated_pd.md's table, term by term, on the model's own methods."""
    n, a, u = policy.layout.n, list(policy.layout.actuated), list(policy.layout.unactuated)
    q, qd = obs[:, :n], obs[:, n : 2 * n]
    qbar = q.copy()
    qbar[:, a] = qbar_a
    if policy.compensation == "feedforward":
        qbar[:, u] = unactuated_equilibrium(policy.model, qbar_a)
    tau = (
        policy.model.gravity_force(q)[:, a]
        + policy.compensation_model.elastic_force(qbar)[:, a]
        + (qbar_a - q[:, a]) @ policy.K_P.T
        - qd[:, a] @ policy.K_D.T
    )
    limit = np.array(policy.layout.torque_limit)
    return np.clip(tau, -limit, limit) if policy.clip else tau


@pytest.mark.parametrize(
    "env_id, kw",
    [
        ("softrigid/Finger-v0", {"coupling": "linear"}),
        ("softrigid/Finger-v0", {"coupling": "distance"}),
        ("softrigid/Finger-v0", {"coupling": "rejection"}),
        ("softrigid/Finger-v0", {"coupling": "neo_hookean"}),
        ("softrigid/Flipper-v0", {"task": "track"}),
        ("softrigid/Testbed-v0", {}),
    ],
)
@pytest.mark.parametrize("compensation", ["feedforward", "feedback", "none"])
@pytest.mark.parametrize("with_reference", [False, True])
def test_batched_law_equals_the_papers_formula(env_id, kw, compensation, with_reference):
    env = gym.make(env_id, random_target=True, **kw)
    m = env.unwrapped._sim.m
    reference = (lambda t: np.full(m, 0.3 + 0.1 * t)) if with_reference else None
    rng = np.random.default_rng(0)
    for K_P, K_D, clip in [(1.0, 0.5, True), (np.linspace(0.5, 3.0, m), 0.3, False)]:
        policy = CollocatedPD.for_env(env, K_P, K_D, compensation, reference=reference, clip=clip)
        n = policy.layout.n
        for B in (1, 5, 5, 1):  # a new batch size, the same targets again, new ones
            obs = np.stack([env.reset(seed=int(rng.integers(1 << 30)))[0] for _ in range(B)])
            obs[:, : 2 * n] += rng.normal(0.0, 0.05, (B, 2 * n))
            for _ in range(2):  # the second call: the targets' terms from the cache
                if with_reference:
                    t = policy._t if policy._t is not None and len(policy._t) == B else [0.0] * B
                    qbar_a = np.stack([reference(tb) for tb in t])
                else:
                    qbar_a = obs[:, 2 * n : 2 * n + m]
                expected = _paper_law(policy, obs, qbar_a)
                got = policy(obs[0]) if B == 1 else policy(obs)
                np.testing.assert_allclose(got.reshape(B, m), expected, rtol=0, atol=SAME_FORMULA)
                assert got.flags.c_contiguous


# ------------------------------------------------------------------------------ the evaluation job
def test_evaluation_job_is_checked_once_copied_and_frozen():
    from dataclasses import FrozenInstanceError

    from softrigid.experiments.checks import UsageError
    from softrigid.experiments.evaluate import EvaluationJob, check_evaluation

    kwargs = {"random_target": True, "model": {"link_mass": 0.2}}
    gains = {"K_P": [1.0, 2.0], "K_D": None}
    job = EvaluationJob("softrigid/Finger-v0", ["pd:none", "zero"], 3, 5, kwargs, gains)
    assert job.policies == ("pd:none", "zero") and job.seeds == [5, 6, 7]
    kwargs["model"]["link_mass"] = 9.0  # the caller's dict changes later: the job does not
    gains["K_P"].append(3.0)
    assert job.env_kwargs["model"]["link_mass"] == 0.2 and job.gains["K_P"] == [1.0, 2.0]
    assert job.policy_gains("pd:none") == {"K_P": [1.0, 2.0], "K_D": 0.5}  # K_D: the default
    with pytest.raises(FrozenInstanceError):
        job.episodes = 4
    assert check_evaluation("softrigid/Finger-v0", ["zero"], episodes=3) == EvaluationJob(
        "softrigid/Finger-v0", ("zero",), 3
    )
    for bad, fragment in [
        ({"policies": "zero"}, "expected a list of policy specs"),
        ({"gains": {"Kp": 1.0}}, "unknown gain 'Kp'"),
        ({"controller": {"coupling": "nope"}}, "controller.coupling='nope'"),
        ({"env_kwargs": {"max_episode_steps": 0}}, "max_episode_steps=0 is out of range"),
        ({"env_kwargs": {"max_episode_steps": 2.5}}, "max_episode_steps=2.5 is not an integer"),
        # issue 20, probe 4: the job names its field (a sweep has no --env-kwargs option), and
        # an episode of 1e9 steps ran 30 s and more without a word
        (
            {"env_kwargs": {"max_episode_steps": -1}},
            "env_kwargs.max_episode_steps=-1 is out of range; expected an integer >= 1",
        ),
        (
            {"env_kwargs": {"max_episode_steps": 10**9}},
            "env_kwargs.max_episode_steps=1000000000 is out of range; expected an integer >= 1 "
            "and <= 1,000,000",
        ),
        (
            {"episodes": 100, "env_kwargs": {"max_episode_steps": 10**6}},
            "with 100 episodes keeps up to 100,000,000 steps; an evaluation keeps at most "
            "20,000,000",
        ),
    ]:
        with pytest.raises(UsageError) as err:
            EvaluationJob(**({"env_id": "softrigid/Finger-v0", "policies": ["zero"]} | bad))
        assert fragment in str(err.value)


def test_evaluate_runs_a_job_and_the_keyword_form_builds_the_same_one(tmp_path):
    from softrigid.experiments.evaluate import EvaluationJob, evaluate
    from softrigid.experiments.run_record import read_run_record

    fields = {
        "episodes": 2,
        "seed": 4,
        "env_kwargs": {"random_target": True, "max_episode_steps": 15},
        "gains": {"K_P": 2.0},
    }
    job = EvaluationJob("softrigid/Testbed-v0", ("pd:feedback",), **fields)
    by_job, tjob = evaluate(job, progress=False, out=tmp_path / "a")
    by_kw, tkw = evaluate(
        env_id="softrigid/Testbed-v0", specs=["pd:feedback"], progress=False, **fields
    )

    def timeless(results):  # action_time_us is a wall time; NaN (never settled) compares as text
        return repr(
            {s: {k: v for k, v in m.items() if k != "action_time_us"} for s, m in results.items()}
        )

    assert timeless(by_job) == timeless(by_kw)
    np.testing.assert_array_equal(tjob["pd:feedback"][1].q, tkw["pd:feedback"][1].q)
    record = read_run_record(tmp_path / "a")
    assert record["seeds"] == [4, 5] and record["policies"]["pd:feedback"]["K_P"] == 2.0
    assert record["args"]["specs"] == ["pd:feedback"] and record["outputs"][0] == "metrics.json"
    with pytest.raises(TypeError, match="not both"):
        evaluate(job, episodes=3)


def test_rollout_vector_does_not_allocate_a_large_step_limit_up_front():
    """max_episode_steps=10**9 (allowed: it ends) used to allocate arrays for 10**9 steps at
    once (238 GiB for 4 copies of the finger); they start at 4096 steps now, and grow."""
    import tracemalloc

    from softrigid.controllers import ZeroPolicy

    venv = gym.make_vec(
        "softrigid/Finger-v0", 4, vectorization_mode="vector_entry_point", max_episode_steps=10**9
    )
    step, steps = venv.step, []

    def ending_after_50(action):  # the episodes end early, as a terminated one would
        obs, reward, terminated, truncated, info = step(action)
        steps.append(1)
        return obs, reward, terminated, truncated | (len(steps) >= 50), info

    venv.step = ending_after_50
    tracemalloc.start()
    try:
        trajs = rollout_vector(venv, ZeroPolicy.for_env(venv), 0)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert [len(t.t) for t in trajs] == [51] * 4
    assert peak < 50e6  # bytes


def test_run_record_lists_only_the_gains_a_policy_used(tmp_path):
    """A sweep over policies and gains may pass a gain no chosen policy uses (the command line
    refuses it): run.yml's gains list it as if it had run no more (was K_I: 5.0 beside pd:*)."""
    from softrigid.experiments.evaluate import EvaluationJob, evaluate, gains_used
    from softrigid.experiments.run_record import read_run_record

    assert gains_used("pd:none") == ("K_P", "K_D") and gains_used("zero") == ()
    assert gains_used("force-pid") == ("K_P", "K_I", "K_D")
    job = EvaluationJob(
        "softrigid/Testbed-v0",
        ("pd:none", "zero"),
        env_kwargs={"max_episode_steps": 5},
        gains={"K_P": 2.0, "K_I": 5.0},
    )
    calls = []
    evaluate(job, progress=False, out=tmp_path, on_start=lambda: calls.append(1))
    assert calls == [1]  # once, before the first episode
    record = read_run_record(tmp_path)
    assert record["gains"] == {"K_P": 2.0, "K_D": 0.02}  # Testbed's K_D; no K_I
    assert record["policies"] == {"pd:none": {"K_P": 2.0, "K_D": 0.02}, "zero": None}


@pytest.mark.parametrize(
    ("env_id", "count"),
    [
        ("softrigid/Finger-v0", 2),
        ("softrigid/Flipper-v0", 1),
        ("softrigid/Testbed-v0", 1),
        ("softrigid/TestbedForce-v0", 1),
        ("softrigid/TestbedHardware-v0", 1),
    ],
)
def test_actuated_count_is_the_envs_without_making_one(env_id, count):
    from softrigid.controllers import ObservationLayout
    from softrigid.experiments.evaluate import actuated_count

    assert actuated_count(env_id) == count
    if env_id != "softrigid/TestbedHardware-v0":  # its make opens a port
        assert ObservationLayout.from_env(gym.make(env_id)).m == count


def test_an_sb3_spec_can_name_a_committed_agent(tmp_path, monkeypatch):
    """Issue 19: `sb3:finger-ppo` is the committed agent of that name, found in the installed
    package from any folder; an unknown name is refused with the names there are."""
    from softrigid.experiments.checks import UsageError
    from softrigid.experiments.evaluate import check_evaluation, evaluate, parse_agent_spec

    monkeypatch.chdir(tmp_path)
    algo, path = parse_agent_spec("sb3:finger-ppo")
    assert algo is None and path.is_dir() and path.name == "finger-ppo"
    results, _ = evaluate(
        "softrigid/Finger-v0",
        ["sb3:finger-ppo"],
        env_kwargs={"max_episode_steps": 20},
        progress=False,
    )
    assert np.isfinite(results["sb3:finger-ppo"]["return"])
    with pytest.raises(UsageError, match=r"sb3:nope.*or a committed agent: .*finger-ppo"):
        check_evaluation(
            "softrigid/Finger-v0", ["sb3:nope"], episodes=1, seed=0, env_kwargs={}, gains={}
        )


def test_evaluate_uses_the_same_seeds_and_writes_metrics(tmp_path):
    results, trajs = evaluate(
        "softrigid/Testbed-v0",
        ["pd:feedforward", "zero"],
        episodes=2,
        seed=4,
        env_kwargs={"random_start": True, "random_target": True, "max_episode_steps": 50},
        out=tmp_path,
        progress=False,
    )
    # every episode metric a sweep can name, but the timing and the force and per-joint ones
    regulation = set(EPISODE_METRICS[: EPISODE_METRICS.index("return") + 1])
    assert len(regulation) == 7
    for spec in ("pd:feedforward", "zero"):
        assert regulation <= set(results[spec])
    # same seeds: both policies start from the same states and targets
    for i in range(2):
        np.testing.assert_array_equal(trajs["pd:feedforward"][i].q[0], trajs["zero"][i].q[0])
        np.testing.assert_array_equal(
            trajs["pd:feedforward"][i].qbar_a[0], trajs["zero"][i].qbar_a[0]
        )
    assert not np.array_equal(trajs["zero"][0].q[0], trajs["zero"][1].q[0])
    import json

    data = json.loads((tmp_path / "metrics.json").read_text())
    assert set(data) == {"pd:feedforward", "zero"}
    assert (tmp_path / "trajectories.png").stat().st_size > 10_000
    assert (tmp_path / "torques.png").stat().st_size > 10_000


def test_default_gains_are_the_same_as_before_for_every_env_id():
    import softrigid.envs as se
    from softrigid.experiments.evaluate import default_gains

    assert set(se.ENV_IDS) <= set(GAINS_BEFORE)
    for env_id, gains in GAINS_BEFORE.items():
        assert default_gains(env_id) == gains, env_id
        assert all(type(v) is float for v in default_gains(env_id).values())
    for unknown in ("softrigid/Nope-v0", "", "CartPole-v1"):
        assert default_gains(unknown) == FALLBACK_BEFORE
    changed = default_gains("softrigid/Finger-v0")
    changed["K_P"] = 99.0  # a fresh copy each call
    assert default_gains("softrigid/Finger-v0")["K_P"] == 1.0


def test_gains_file_is_package_data_and_the_policies_use_it():
    import importlib.resources

    import gymnasium as gym
    from softrigid.experiments.evaluate import make_policy

    source = importlib.resources.files("softrigid.experiments").joinpath("config/gains.yml")
    assert source.is_file()
    assert {k: v for k, v in yaml.safe_load(source.read_text()).items() if k != "default"} == (
        GAINS_BEFORE
    )
    env = gym.make("softrigid/Flipper-v0")
    policy = make_policy("pd:feedback", env)
    np.testing.assert_allclose(policy.K_P, [[2.0]])
    np.testing.assert_allclose(policy.K_D, [[0.3]])
    policy = make_policy("pd:feedback", env, {"K_P": 5.0, "K_D": None})
    np.testing.assert_allclose(policy.K_P, [[5.0]])
    np.testing.assert_allclose(policy.K_D, [[0.3]])
    env.close()


def test_evaluate_from_python_records_given_gains_and_seeds(tmp_path):
    from softrigid.experiments.evaluate import evaluate
    from softrigid.experiments.run_record import read_run_record

    evaluate(
        "softrigid/Finger-v0",
        ["pd:feedforward", "zero"],
        episodes=3,
        seed=7,
        env_kwargs={"coupling": "neo_hookean", "max_episode_steps": 20},
        gains={"K_P": [2.0, 3.0], "K_D": None},
        out=tmp_path,
        progress=False,
        argv=["my-script", "--flag"],
    )
    record = read_run_record(tmp_path / "run.yml")
    assert record["argv"] == ["my-script", "--flag"]
    assert record["env_kwargs"] == {"coupling": "neo_hookean", "max_episode_steps": 20}
    assert record["seed"] == 7 and record["seeds"] == [7, 8, 9]
    assert record["gains"] == {"K_P": [2.0, 3.0], "K_D": 0.5}  # K_D: the finger's default
    assert record["policies"] == {"pd:feedforward": {"K_P": [2.0, 3.0], "K_D": 0.5}, "zero": None}


@pytest.mark.parametrize("spec", ["sb3:{missing}", "sb3:ppo:{missing}", "sb3:PPO:{missing}"])
def test_parse_agent_spec_gives_a_path_or_a_refusal(tmp_path, spec):
    """Review of issue 20: a path that is not there came back as given (the generic ValueError
    fell back to the raw text), so ``load_agent`` went on with it; now it is refused, named."""
    from softrigid.experiments.checks import UsageError
    from softrigid.experiments.evaluate import parse_agent_spec

    missing = tmp_path / "no-run"
    text = spec.format(missing=missing)
    with pytest.raises(UsageError, match=f"{missing} does not exist; expected a softrigid train"):
        parse_agent_spec(text)
    missing.mkdir()
    algo, path = parse_agent_spec(text)
    assert path == missing and algo == ("ppo" if ":ppo:" in text.lower() else None)
