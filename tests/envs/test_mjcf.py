"""MuJoCo as an independent check of the dynamics: the same robot written as MJCF (linear coupling
as a fixed tendon with stiffness) must follow the same trajectories."""

from __future__ import annotations

import numpy as np
import pytest
import softrigid.envs as se
from softrigid.envs.mjcf import to_mjcf

mujoco = pytest.importorskip("mujoco")


@pytest.mark.parametrize(
    "params", [se.FingerParams(), se.FlipperParams()], ids=["finger", "flipper"]
)
def test_trajectories_agree_with_mujoco(params):
    model = params.build("linear")
    m = mujoco.MjModel.from_xml_string(to_mjcf(model, timestep=0.001))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    q0 = np.array(model.joint_rest) + rng.normal(size=model.n) * 0.3
    qd0 = rng.normal(size=model.n) * 0.5
    tau = rng.normal(size=model.m) * 0.3
    d.qpos[:], d.qvel[:], d.ctrl[:] = q0, qd0, tau
    X = np.concatenate([q0, qd0])[None].copy()
    u = np.zeros((1, model.n))
    u[0, list(model.actuated)] = tau
    for _ in range(200):  # 2 s in 10 ms control steps of 10 RK4 steps
        mujoco.mj_step(m, d, 10)
        model.step(X, u, 0.01, 10)
        np.testing.assert_allclose(X[0, : model.n], d.qpos, atol=1e-9)
        np.testing.assert_allclose(X[0, model.n :], d.qvel, atol=1e-9)


def test_nonlinear_couplings_have_no_mjcf_form():
    with pytest.raises(ValueError, match="only linear couplings"):
        to_mjcf(se.FingerParams().build("neo_hookean"))
