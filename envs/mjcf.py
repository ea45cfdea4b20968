"""Export a :class:`~softrigid.envs.multibody.MultibodyModel` to MuJoCo's MJCF.

For an independent check of the dynamics and for the speed benchmark: hinge joints about z with
their springs and damping, one body per link with its mass, centre of mass and inertia, gravity
along -y, each (linear) coupling element as a fixed tendon with stiffness, actuators as motors,
RK4 at the physics step. Only linear couplings, diagonal damping and no walls or locked joints
can be written this way; anything else raises ``ValueError``.
"""

from __future__ import annotations

import numpy as np

from .coupling import Linear
from .multibody import MultibodyModel

__all__ = ["to_mjcf"]


def to_mjcf(model: MultibodyModel, timestep: float = 0.001) -> str:
    """MJCF text of ``model`` with RK4 at ``timestep`` s."""
    D = model.damping
    if not np.allclose(D, np.diag(np.diag(D))):
        raise ValueError("to_mjcf: only diagonal damping has an MJCF form (joint damping)")
    if model.walls or any(model.locked):
        raise ValueError("to_mjcf: walls and locked joints have no MJCF form here")
    for e in model.couplings:
        if not isinstance(e.model, Linear):
            raise ValueError(
                f"to_mjcf: coupling {e.label} uses {e.model.name}; only linear couplings map to "
                "fixed tendons"
            )
    children: dict[int, list[int]] = {}
    for i, p in enumerate(model.parent):
        children.setdefault(p, []).append(i)

    def body(i: int, indent: str) -> str:
        p = model.parent[i]
        pos = f"{model.length[p]} 0 0" if p >= 0 else "0 0 0"
        # A planar link only needs its inertia about z; the other two axes are kept small but
        # consistent with the triangle inequality MJCF enforces.
        izz = model.inertia[i]
        inner = "".join(body(c, indent + "  ") for c in children.get(i, []))
        return (
            f'{indent}<body name="link{i}" pos="{pos}">\n'
            f'{indent}  <joint name="q{i}" type="hinge" axis="0 0 1" '
            f'stiffness="{model.joint_stiffness[i]!r}" springref="{model.joint_rest[i]!r}" '
            f'damping="{float(D[i, i])!r}"/>\n'
            f'{indent}  <inertial pos="{model.com[i]!r} 0 0" mass="{model.mass[i]!r}" '
            f'diaginertia="{izz * 1e-3!r} {izz!r} {izz!r}"/>\n'
            f"{inner}{indent}</body>\n"
        )

    bodies = "".join(body(i, "    ") for i in children.get(-1, []))
    tendons = ""
    for k, e in enumerate(model.couplings):
        joints = "".join(
            f'<joint joint="q{i}" coef="{c!r}"/>' for i, c in enumerate(e.c) if c != 0.0
        )
        tendons += (
            f'    <fixed name="coupling{k}" stiffness="{e.k * e.model.ddphi0!r}" '
            f'springlength="{e.rest!r} {e.rest!r}">{joints}</fixed>\n'
        )
    motors = "".join(f'    <motor joint="q{j}" gear="1"/>\n' for j in model.actuated)
    return (
        "<mujoco>\n"
        '  <compiler angle="radian"/>\n'
        f'  <option timestep="{timestep!r}" integrator="RK4" gravity="0 {-model.gravity!r} 0">\n'
        '    <flag contact="disable"/>\n'
        "  </option>\n"
        "  <worldbody>\n"
        f"{bodies}"
        "  </worldbody>\n"
        f"  <tendon>\n{tendons}  </tendon>\n"
        f"  <actuator>\n{motors}  </actuator>\n"
        "</mujoco>\n"
    )
