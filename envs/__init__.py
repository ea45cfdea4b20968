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

# The ids and their registration live in the top package (envs/_root: importing softrigid
# registers them without this package's imports), which importing softrigid.envs imports first.
from .. import ENV_IDS, HARDWARE_ENV_ID  # noqa: E402
from .coupling import (  # noqa: E402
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
