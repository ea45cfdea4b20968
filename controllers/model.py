"""The controller's own copy of the robot model, which may differ from the plant's."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from softrigid.envs.multibody import MultibodyModel
from softrigid.envs.robot_params import RobotParams, check_overrides, params_from

__all__ = ["PLANT_ONLY", "controller_model"]

#: Parameters of the plant's integration that a controller's model has no use for (what each is).
PLANT_ONLY = {
    "dt": "the plant's control step (s)",
    "substeps": "the plant's RK4 substeps per control step",
}


def controller_model(env: Any, *, model: Any = None, coupling: Any = None) -> MultibodyModel:
    """The robot model a model-based controller of ``env`` uses.

    - default: the plant's model, without the things a controller does not know about (walls,
      the clamp, the testbed twin's unmodeled effects);
    - ``model``: a ``MultibodyModel`` (used as is), a parameter object of the env's robot, or a dict
      of overrides of the plant's parameters (``{"coupling_stiffness": 0.3}``);
    - ``coupling``: build the model on another coupling law (a name or a ``CouplingModel``).
    """
    if isinstance(model, MultibodyModel):
        if coupling is not None:
            raise ValueError("give either model=MultibodyModel(...) or coupling=, not both")
        return model
    base = getattr(env, "unwrapped", env)
    plant_params = getattr(base, "params", None)
    if not isinstance(plant_params, RobotParams):
        raise TypeError(f"{env!r} is not a softrigid env; pass model=MultibodyModel(...)")
    if model is None:
        params = plant_params
    elif isinstance(model, dict):
        check_overrides(type(plant_params), model)
        for key in sorted(set(model) & set(PLANT_ONLY)):
            # a controller acts at the env's control step: its model is never integrated, so a
            # dt of 1.0 s here was accepted and changed nothing
            raise ValueError(
                f"model={{{key!r}: {model[key]!r}}}: {key} is {PLANT_ONLY[key]}, not part of a "
                f"controller's model (the controller acts at the env's step, "
                f"{plant_params.dt:g} s); leave it out, or give it to the env: "
                f"gym.make(id, model={{{key!r}: ...}})"
            )
        params = replace(plant_params, **model)
    else:
        params = params_from(type(plant_params), model)
    if model is None and coupling is None and getattr(base.model, "effects", None) is None:
        return replace(base.model, walls=(), locked=None)
    # The twin's effects (friction, backlash, viscoelastic silicone) are the plant's, never the
    # controller's: it keeps the nominal model (with backlash the plant moved the rotor's
    # inertia off link 1; the nominal build keeps it there).
    return params.build(base.coupling if coupling is None else coupling)
