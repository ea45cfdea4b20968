"""Compile (or load from numba's disk cache) every compiled path the envs take, ahead of use.

:func:`warm_up` runs each kernel once on small models of the three robots, so that a process that
must answer promptly afterwards (an emulator, a timed test) does not compile on its first packet.
The wheel's build runs it too, for a portable CPU, and ships the result (``envs/kernel_cache.py``;
docs/models.md, "The first step on a fresh install"). It lives apart from ``dispatch`` because it
builds robots, and the robots' models import ``dispatch``.
"""

from __future__ import annotations

import time

import numpy as np

from .dispatch import (
    diagnostics,
    equilibrium_newton,
    integrate,
    make_env_step,
    refine_equilibrium,
)
from .robot_params import FingerParams, FlipperParams, TestbedParams
from .step_contract import REWARD_WEIGHTS, StepLayout

__all__ = ["warm_up"]


def warm_up() -> float:
    """Compile (or load from numba's disk cache) every compiled path an env takes once, on small
    models of the three robots: integration, diagnostics, the env step (serial and threaded), the
    equilibrium Newton and its tracking form. Returns the seconds (wall) it took. A cold compile
    takes about a minute of CPU (each robot size has its own code); from the cache, about a
    second."""
    start = time.perf_counter()
    testbed = TestbedParams()
    models = [
        FingerParams().build("linear"),
        FlipperParams().build("neo_hookean"),
        testbed.build("rejection", walls=(testbed.force_wall(),), locked=(False, True)),
    ]
    for model in models:
        x = np.zeros((2, 2 * model.n))
        x[:, : model.n] = np.array(model.joint_rest)
        u = np.zeros((2, model.n))
        integrate(model, x.copy(), u, 0.01, 2)  # (the threaded form: no env calls it)
        diagnostics(model, x)
        equilibrium_newton(model, x.copy(), 1e-12, 5)
        aidx = np.array(model.actuated, dtype=np.int64)
        uidx = np.array(model.unactuated, dtype=np.int64)
        qbar, q_u = np.zeros((2, model.m)), np.zeros((2, len(uidx)))
        refine_equilibrium(model, x[:, : model.n].copy(), qbar, q_u, aidx, uidx, 1e-12, 5)
        layout = StepLayout(
            n=model.n,
            m=model.m,
            goal_dim=model.m,
            n_walls=len(model.walls),
            n_couplings=len(model.couplings),
        )
        for parallel in (False, True):
            step = make_env_step(
                model,
                layout,
                dt=0.01,
                substeps=2,
                force_task=False,
                weights=REWARD_WEIGHTS,
                torque_limit=np.ones(model.m),
                batch=2,
                parallel=parallel,
            )
            goal = np.zeros((2, model.m))
            step(x.copy(), np.zeros((2, model.m)), u, goal, goal, layout.buffer(2))
    _warm_up_testbed_effects()
    return time.perf_counter() - start


def _warm_up_testbed_effects() -> None:
    """The testbed twin's effects (``effects="testbed"``: an extended state, the motor curve and
    the sensing) run kernels of their own; they are reached through the envs themselves, single
    and threaded, so that whatever the twin's step calls is compiled."""
    import gymnasium as gym

    from .vector_env import MIN_THREADED_BATCH

    for env_id in ("softrigid/Testbed-v0", "softrigid/TestbedForce-v0"):
        env = gym.make(env_id, effects="testbed")
        env.reset(seed=0)
        env.step(np.zeros(env.action_space.shape))
        env.close()
        venv = gym.make_vec(env_id, num_envs=MIN_THREADED_BATCH, effects="testbed")
        venv.reset(seed=0)
        venv.step(np.zeros(venv.action_space.shape))
        venv.close()
