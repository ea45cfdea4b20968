"""softrigid: Gymnasium environments, controllers and hardware tools for intrinsically elasticity
coupled soft-rigid robots (Patterson, Della Santina, Rus, ICRA 2024).

Importing ``softrigid`` registers the env ids (``softrigid/Finger-v0``, ``Flipper-v0``,
``Testbed-v0``, ``TestbedForce-v0`` and the real ``TestbedHardware-v0``) with Gymnasium, by name
only: an id's code (numba, the hardware stack) is imported by ``gymnasium.make``, torch never.
The subpackages ``softrigid.envs``, ``.controllers``, ``.hardware`` and ``.experiments`` load on
first use. This file is ``envs/_root/__init__.py`` in the source tree (pyproject.toml maps it;
docs/models.md, "The first step on a fresh install", says why it lives there).
"""

from __future__ import annotations

import importlib
from types import ModuleType

__version__ = "0.1.0"

__all__ = ["__version__", "ENV_IDS", "HARDWARE_ENV_ID", "register_envs"]

# id -> (env class, vector env class in softrigid.envs, max_episode_steps at the default 10 ms step)
_ENVS = {
    "softrigid/Finger-v0": ("FingerEnv", "FingerVectorEnv", 2000),
    "softrigid/Flipper-v0": ("FlipperEnv", "FlipperVectorEnv", 1000),
    "softrigid/Testbed-v0": ("TestbedEnv", "TestbedVectorEnv", 1000),
    "softrigid/TestbedForce-v0": ("TestbedForceEnv", "TestbedForceVectorEnv", 1000),
}
ENV_IDS = tuple(_ENVS)
HARDWARE_ENV_ID = "softrigid/TestbedHardware-v0"

_SUBPACKAGES = ("envs", "controllers", "hardware", "experiments")


def register_envs() -> None:
    """Register every id with Gymnasium (entry points as strings; ids already there are kept)."""
    from gymnasium.envs.registration import register, registry

    if HARDWARE_ENV_ID not in registry:
        # The real testbed over dynamixel-sdk (softrigid.hardware); 10 s at its default 200 Hz.
        register(
            id=HARDWARE_ENV_ID,
            entry_point="softrigid.hardware.env:TestbedHardwareEnv",
            max_episode_steps=2000,
            nondeterministic=True,  # a real device: the same seed does not give the same steps
        )
    for env_id, (env, vec, steps) in _ENVS.items():
        if env_id not in registry:
            register(
                id=env_id,
                entry_point=f"softrigid.envs:{env}",
                vector_entry_point=f"softrigid.envs:{vec}",
                max_episode_steps=steps,
            )


register_envs()


def __getattr__(name: str) -> ModuleType:
    # `import softrigid; softrigid.envs.FingerEnv` works without importing every subpackage first.
    if name in _SUBPACKAGES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
