"""controllers/model.py: the model a controller holds (mismatch, the twin's effects, refusals)."""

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


def test_controller_model_mismatch_is_first_class():
    env = gym.make("softrigid/Finger-v0", coupling="neo_hookean")
    same = CollocatedPD.for_env(env)
    other = CollocatedPD.for_env(env, coupling="linear")
    stiffer = CollocatedPD.for_env(env, model={"coupling_stiffness": 3.0})
    assert isinstance(same.model.couplings[0].model, se.NeoHookean)
    assert isinstance(other.model.couplings[0].model, se.Linear)
    assert isinstance(stiffer.model.couplings[0].model, se.NeoHookean)
    assert stiffer.model.couplings[0].k * stiffer.model.couplings[0].model.ddphi0 == pytest.approx(
        3.0
    )
    # a mismatched model regulates to its own idea of the equilibrium: a small, nonzero error
    _, m_other = run_episode(env, other)
    _, m_same = run_episode(env, same)
    assert m_same["steady_state_error"] < 1e-4 < m_other["steady_state_error"] < 0.2


@pytest.mark.parametrize("env_id", ["softrigid/Testbed-v0", "softrigid/TestbedForce-v0"])
def test_the_twins_effects_are_the_plants_not_the_controllers(env_id):
    """A controller of the twin (effects="testbed") holds the nominal model: the effects are what
    the plant has and the model lacks, so its law equals the ideal env's law."""
    twin, ideal = gym.make(env_id, effects="testbed"), gym.make(env_id)
    assert twin.unwrapped.model.effects is not None
    make = SensorlessForcePID.for_env if "Force" in env_id else CollocatedPD.for_env
    on_twin, on_ideal = make(twin), make(ideal)
    assert on_twin.model.effects is None
    np.testing.assert_array_equal(
        on_twin.model.mass_matrix(np.zeros(2)), on_ideal.model.mass_matrix(np.zeros(2))
    )
    obs, _ = ideal.reset(seed=0)
    np.testing.assert_array_equal(on_twin(obs), on_ideal(obs))


def test_controller_refusals_name_what_is_wrong():
    """Issue 20's probe: a force PID on a regulation env read a contact radius it has not (an
    AttributeError); an unknown model field was a raw TypeError from the parameter class."""
    with pytest.raises(ValueError, match="needs a force task; this env's task is 'regulate'"):
        SensorlessForcePID.for_env(gym.make("softrigid/Finger-v0"))
    with pytest.raises(ValueError, match=r"unknown field\(s\) 'nope' for FingerParams; accepted: "):
        CollocatedPD.for_env(gym.make("softrigid/Finger-v0"), model={"nope": 1})


@pytest.mark.parametrize(
    ("env_id", "make", "model", "words"),
    [
        # probe 5, low list: accepted, and the controller's model is never integrated
        (
            "softrigid/Finger-v0",
            CollocatedPD.for_env,
            {"dt": 1.0},
            "dt is the plant's control step",
        ),
        ("softrigid/Testbed-v0", CollocatedPD.for_env, {"substeps": 50}, "substeps is the plant's"),
        (
            "softrigid/TestbedForce-v0",
            SensorlessForcePID.for_env,
            {"coupling_stiffness": 0.3, "dt": 0.001},
            r"model=\{'dt': 0.001\}: dt is the plant's control step \(s\), not part of a "
            r"controller's model \(the controller acts at the env's step, 0.01 s\)",
        ),
    ],
)
def test_a_controller_model_refuses_the_plants_integration_settings(env_id, make, model, words):
    with pytest.raises(ValueError, match=words):
        make(gym.make(env_id), model=model)
