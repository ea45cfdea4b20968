"""softrigid.envs: planar multibody physics, coupling models, the paper's robots and their envs.

Importing this package registers the Gymnasium ids ``softrigid/Finger-v0``, ``softrigid/Flipper-v0``,
``softrigid/Testbed-v0`` and ``softrigid/TestbedForce-v0``, each with a native vector entry point
(``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``). Without importing
it first, name the module in the id: ``gymnasium.make("softrigid.envs:softrigid/Finger-v0")``
imports it and registers the ids (what rl-baselines3-zoo's ``--gym-packages softrigid.envs`` does too).
"""

from __future__ import annotations

import os

# The vector envs' threaded kernels run on numba's OpenMP layer, whose threads by default spin for a
# while after each parallel step instead of sleeping. When another process holds a core (a sweep's
# other workers, torch, a second env), the spinning thread and the working one fight for it: a
# threaded step of 8 copies measured 37x slower than the serial one, and 4x at 256 copies. Passive
# threads sleep at once; they cost nothing measurable at these step sizes. Set before numba loads
# OpenMP; a value the user has set wins (OMP_WAIT_POLICY=ACTIVE brings the spinning back).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from gymnasium.envs.registration import register, registry  # noqa: E402

from .coupling import (
    CouplingModel,
    Distance,
    Linear,
    NeoHookean,
    Rejection,
    coupling_names,
    make_coupling,
    register_coupling,
)
from .disturbance import Pulse
from .equilibrium import EquilibriumError, unactuated_equilibrium, wall_holding_pose
from .finger import FingerEnv, FingerVectorEnv
from .flipper import FlipperEnv, FlipperVectorEnv
from .multibody import CouplingElement, MultibodyModel, Wall
from .observation_layout import ObservationLayout
from .robot_params import FingerParams, FlipperParams, RobotParams, TestbedParams
from .testbed import TestbedEnv, TestbedForceEnv, TestbedForceVectorEnv, TestbedVectorEnv
from .warm_up import warm_up

__all__ = [
    "CouplingModel",
    "Linear",
    "Distance",
    "Rejection",
    "NeoHookean",
    "coupling_names",
    "make_coupling",
    "register_coupling",
    "Pulse",
    "EquilibriumError",
    "unactuated_equilibrium",
    "wall_holding_pose",
    "MultibodyModel",
    "CouplingElement",
    "Wall",
    "ObservationLayout",
    "RobotParams",
    "FingerParams",
    "FlipperParams",
    "TestbedParams",
    "FingerEnv",
    "FingerVectorEnv",
    "FlipperEnv",
    "FlipperVectorEnv",
    "TestbedEnv",
    "TestbedVectorEnv",
    "TestbedForceEnv",
    "TestbedForceVectorEnv",
    "ENV_IDS",
    "HARDWARE_ENV_ID",
    "warm_up",
]

# id -> (env class, vector env class, max_episode_steps at the default 10 ms step)
_ENVS = {
    "softrigid/Finger-v0": ("FingerEnv", "FingerVectorEnv", 2000),
    "softrigid/Flipper-v0": ("FlipperEnv", "FlipperVectorEnv", 1000),
    "softrigid/Testbed-v0": ("TestbedEnv", "TestbedVectorEnv", 1000),
    "softrigid/TestbedForce-v0": ("TestbedForceEnv", "TestbedForceVectorEnv", 1000),
}
ENV_IDS = tuple(_ENVS)

HARDWARE_ENV_ID = "softrigid/TestbedHardware-v0"
if HARDWARE_ENV_ID not in registry:
    # The real testbed over dynamixel-sdk (softrigid.hardware); 10 s at its default 200 Hz.
    register(
        id=HARDWARE_ENV_ID,
        entry_point="softrigid.hardware.env:TestbedHardwareEnv",
        max_episode_steps=2000,
        nondeterministic=True,  # a real device: the same seed does not give the same steps
    )

for _id, (_env, _vec, _steps) in _ENVS.items():
    if _id not in registry:
        register(
            id=_id,
            entry_point=f"softrigid.envs:{_env}",
            vector_entry_point=f"softrigid.envs:{_vec}",
            max_episode_steps=_steps,
        )
