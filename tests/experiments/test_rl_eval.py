"""The RL evaluation protocol (rliable's IQM and stratified-bootstrap interval over seeds, on the
controllers' seeded episodes); the leaderboard built from it: test_leaderboard.py."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import softrigid.envs  # noqa: F401
from scipy import stats
from softrigid.controllers import CollocatedPD
from softrigid.experiments.evaluate import episode_metrics, rollout
from softrigid.experiments.rl_eval import episode_scores, iqm_interval, learning_curves

pytest.importorskip("rliable", reason="the evaluation protocol needs rliable (the rl extra)")


def test_iqm_is_the_interquartile_mean_and_its_interval_covers_it():
    rng = np.random.default_rng(0)
    scores = rng.normal(size=(5, 20)) + np.arange(5)[:, None]  # seeds differ
    point, low, high = iqm_interval(scores, reps=300)
    np.testing.assert_allclose(point, stats.trim_mean(scores.reshape(-1), 0.25))
    assert low < point < high
    tight = iqm_interval(scores - (np.arange(5)[:, None]), reps=300)
    assert tight[2] - tight[1] < high - low  # less spread between seeds, a narrower interval
    one = iqm_interval(scores[:1])
    assert one[0] == one[1] == one[2]  # one run (a controller): no interval over runs
    never = scores.copy()
    never[0, 0] = np.inf
    assert np.isnan(iqm_interval(never)[1])


def test_episode_scores_are_the_controllers_episodes():
    """The batched evaluation gives, episode for episode, what `softrigid evaluate` gives on the
    single env with seeds 0, 1, ..."""
    kw = {"random_target": True, "max_episode_steps": 300}
    got = episode_scores(
        "softrigid/Finger-v0",
        lambda env: CollocatedPD.for_env(env, compensation="none"),
        episodes=3,
        env_kwargs=kw,
    )
    env = gym.make("softrigid/Finger-v0", **kw)
    pd = CollocatedPD.for_env(env, compensation="none")
    layout = env.unwrapped.observation_layout
    for i in range(3):
        m = episode_metrics(rollout(env, pd, i), layout.actuated, layout.task, layout.dt)
        np.testing.assert_allclose(got["return"][i], m["return"], rtol=1e-9)
        np.testing.assert_allclose(got["steady_state_error"][i], m["steady_state_error"])


def test_learning_curves_on_a_common_grid(tmp_path):
    for i, scale in enumerate((1.0, 2.0)):
        run = tmp_path / f"seed-{i}"
        run.mkdir()
        (run / "evaluations.csv").write_text(
            "timesteps,mean_return,final_error,wall_time_s\n"
            f"100,{-100 * scale},0.5,1.0\n200,{-50 * scale},0.25,2.0\n"
        )
    c = learning_curves([tmp_path / "seed-0", tmp_path / "seed-1"], points=4)
    np.testing.assert_allclose(c["steps"], [50, 100, 150, 200])
    np.testing.assert_allclose(c["mean_return"][:, 1:], [[-100, -75, -50], [-200, -150, -100]])
    assert np.isnan(c["mean_return"][:, 0]).all()  # before the first evaluation: unknown


def test_a_train_folder_is_evaluated_by_its_final_model(tmp_path):
    """The protocol's model selection is the final model: sb3:RUN alone is best_model.zip,
    chosen on 5 evaluation episodes."""
    from softrigid.experiments.rl_eval import final_model_spec

    run = tmp_path / "run"
    run.mkdir()
    (run / "best_model.zip").write_bytes(b"")
    assert final_model_spec(run) == f"sb3:{run}"  # no final model: the folder as sb3: reads it
    (run / "model.zip").write_bytes(b"")
    assert final_model_spec(run) == f"sb3:{run / 'model.zip'}"
    assert final_model_spec(run / "model.zip") == f"sb3:{run / 'model.zip'}"
