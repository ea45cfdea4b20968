"""experiments/plots.py: an evaluation's figures, one file each, with what each promises to show."""

from __future__ import annotations

import gymnasium as gym
import matplotlib.pyplot as plt
import numpy as np
import pytest
import softrigid.envs  # noqa: F401  (registers the ids)
from matplotlib.image import imread
from softrigid.experiments.evaluate import make_policy, rollout
from softrigid.experiments.plots import plot_evaluation, time_axes


def _episodes(env_id: str, specs: list[str], steps: int = 40) -> dict:
    env = gym.make(env_id, max_episode_steps=steps)
    out = {spec: [rollout(env, make_policy(spec, env), seed=0)] for spec in specs}
    env.close()
    return out


@pytest.mark.parametrize(
    ("env_id", "specs", "files", "panels"),
    [
        ("softrigid/Finger-v0", ["pd:feedforward", "zero"], ["trajectories.png", "torques.png"], 3),
        (
            "softrigid/TestbedForce-v0",
            ["force-pid"],
            ["trajectories.png", "torques.png", "force.png"],
            2,
        ),
    ],
)
def test_plot_evaluation_writes_one_figure_per_quantity(tmp_path, env_id, specs, files, panels):
    trajectories = _episodes(env_id, specs)
    paths = plot_evaluation(env_id, trajectories, tmp_path, {})
    assert paths == [tmp_path / f for f in files]
    for path in paths:
        image = imread(path)
        assert image.ndim == 3 and len(np.unique(image.reshape(-1, image.shape[-1]), axis=0)) > 10
    # one panel per joint, stacked: the trajectories figure grows with the joint count
    height = imread(tmp_path / "trajectories.png").shape[0]
    assert height == round(120 * (1.9 * panels + 0.6))


def test_time_axes_labels_a_plot_over_time():
    fig, ax = plt.subplots()
    ax.plot([0.0, 1.0], [0.0, 1.0], label="a line")
    time_axes(ax, "contact force (N)")
    assert ax.get_xlabel() == "t (s)" and ax.get_ylabel() == "contact force (N)"
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["a line"]
    plt.close(fig)
