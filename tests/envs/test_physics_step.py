"""envs/physics_step.py: a physics step (dt / substeps, RK4) that makes a rest-pose mode grow is
refused at construction, and the substeps and dt the message names are ones that do."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest
from softrigid.envs.physics_step import _growth, check_physics_step, rest_modes

ENV_IDS = ["softrigid/Finger-v0", "softrigid/Flipper-v0", "softrigid/Testbed-v0"]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_every_default_physics_step_resolves_its_rest_modes(env_id):
    sim = gym.make(env_id).unwrapped.simulation
    modes = rest_modes(sim.model)
    assert modes.shape == (
        2 * sum(not (sim.model.locked and sim.model.locked[i]) for i in range(sim.model.n)),
    )
    assert np.all(modes.real <= 1e-9)  # the plant at rest is stable (damped or conservative)
    assert _growth(sim.dt / sim.substeps, modes) <= 1.0 + 1e-9


@pytest.mark.parametrize(
    ("env_id", "model"),
    [
        ("softrigid/Finger-v0", {"dt": 1.0}),
        ("softrigid/Finger-v0", {"coupling_stiffness": 1e8}),
        ("softrigid/Testbed-v0", {"dt": 0.5, "substeps": 1}),
    ],
)
def test_the_remedies_the_refusal_names_are_accepted(env_id, model):
    with pytest.raises(ValueError, match="too long for this robot") as caught:
        gym.make(env_id, model=model)
    text = str(caught.value)
    substeps = int(re.search(r"give substeps >= (\d+)", text).group(1))
    dt = float(re.search(r"or dt <= ([0-9.e+-]+) s", text).group(1))
    if substeps <= 10_000:
        gym.make(env_id, model={**model, "substeps": substeps}).reset(seed=0)
    gym.make(env_id, model={**model, "dt": dt}).reset(seed=0)
    # one substep fewer than named still grows: the bound is the smallest that does
    if substeps > 1:
        with pytest.raises(ValueError, match="too long for this robot"):
            gym.make(env_id, model={**model, "substeps": substeps - 1})


def test_the_owner_is_named():
    sim = gym.make("softrigid/Finger-v0").unwrapped.simulation
    with pytest.raises(ValueError, match=r"^MyParams.dt=10 s with substeps=1 "):
        check_physics_step(sim.model, 10.0, 1, "MyParams")
    check_physics_step(sim.model, sim.dt, sim.substeps, "MyParams")  # the default passes
