"""Cross-cutting: longer variants, run on demand: ``pytest -m slow`` (CI runs the short ones)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import softrigid.envs  # noqa: F401
from softrigid.experiments.collect import collect
from softrigid.experiments.identify import identify

pytestmark = pytest.mark.slow


def test_paper_protocol_90_trials_with_noise_ranks_the_true_model_first(tmp_path):
    path = tmp_path / "trials.csv"
    collect(
        "softrigid/Testbed-v0",
        trials=90,
        out=path,
        env_kwargs={"coupling": "neo_hookean"},
        noise_q=2e-3,
        noise_tau=5e-3,
        progress=False,
    )
    fits, summary = identify(path)
    ranking = [m for m, _ in sorted(fits.items(), key=lambda kv: -kv[1].r2)]
    assert ranking == [
        "neo_hookean",
        "linear",
        "distance",
        "rejection",
    ]  # measured: 0.9997, 0.81, 0.76, 0.56
    assert fits["neo_hookean"].coupling_stiffness == pytest.approx(0.25, rel=0.01)
    assert summary["trials"] == 90


@pytest.mark.parametrize(
    "env_id", ["softrigid/Finger-v0", "softrigid/Flipper-v0", "softrigid/TestbedForce-v0"]
)
def test_long_batched_rollout_equals_single_envs(env_id):
    N, seed = 16, 11
    venv = gym.make_vec(env_id, num_envs=N, random_start=True, random_target=True)
    singles = [gym.make(env_id, random_start=True, random_target=True) for _ in range(N)]
    obs_v, _ = venv.reset(seed=seed)
    obs_s = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    rng = np.random.default_rng(1)
    done = np.zeros(N, bool)
    for _ in range(1200):  # past the 1000-step truncation of the 10 s envs: autoreset included
        actions = rng.uniform(-0.05, 0.05, (N,) + singles[0].action_space.shape)
        obs_v, _, term_v, trunc_v, _ = venv.step(actions)
        for i, env in enumerate(singles):
            if done[i]:
                obs_s[i], _ = env.reset()
                done[i] = False
            else:
                obs_s[i], _, te, tr, _ = env.step(actions[i])
                done[i] = te or tr
        np.testing.assert_allclose(obs_v, np.array(obs_s), rtol=0, atol=1e-12)
