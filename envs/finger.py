"""``softrigid/Finger-v0``: the paper's 3-link finger with joint springs and a q2-q3 coupling."""

from __future__ import annotations

from typing import Any

from .env_spec import RobotSpec
from .robot_params import FingerParams
from .single_env import SoftRigidEnv
from .task import Task
from .vector_env import SoftRigidVectorEnv

__all__ = ["FINGER", "FingerEnv", "FingerVectorEnv"]

FINGER_TASK = Task(
    kind="regulate",
    default_target=(-1.1, 0.7),
    target_low=(-1.5, -0.5),
    target_high=(0.0, 1.2),
)


def _finger_task(params: FingerParams, options: dict[str, Any]) -> tuple[Task, dict[str, Any]]:
    return FINGER_TASK, {}


#: What the finger's env adds to the shared ones: its parameters and its task.
FINGER = RobotSpec(name="FingerEnv", params_cls=FingerParams, task=_finger_task)


class FingerEnv(SoftRigidEnv):
    """
    ## Description

    The finger of the paper's Fig. 1b, simulated in its Fig. 3: one chain of three rigid links in
    the vertical plane (gravity along -y), a torsional spring on every joint and an elastic
    coupling between the second and third joints, ``delta = q2 - q3``. Joints 1 and 2 are actuated
    (``q_a = (q1, q2)``), joint 3 is not (``q_u = q3``). The task is to regulate ``q_a`` to
    ``qbar_a``; the paper's reference is ``(-1.1, 0.7)`` rad. Dynamics: paper eq. (dynamics), see
    ``docs/models.md``; integration: RK4, ``substeps`` per control step ``dt``.

    ## Action Space

    ``Box(-torque_limit, torque_limit, (2,), float64)``: torques ``(tau_1, tau_2)`` in N m on joints
    1 and 2 (clipped to the limit; a non-finite action raises ``ValueError``).

    ## Observation Space

    ``Box(-inf, inf, (8,), float64)``:

    | index | observation | unit |
    |---|---|---|
    | 0-2 | joint angles ``q1, q2, q3`` (each relative to its parent link; q1 to the +x axis) | rad |
    | 3-5 | joint velocities ``q1', q2', q3'`` | rad/s |
    | 6-7 | target ``qbar_a = (qbar_1, qbar_2)`` | rad |

    ## Rewards

    ``-(w_error |q_a - qbar_a|^2 + w_velocity |q'|^2 + w_torque |tau / torque_limit|^2)`` per step,
    weights ``reward_weights`` (default 1, 0.01, 0.001); the three terms are in ``info``
    (``reward_error``, ``reward_velocity``, ``reward_torque``).

    ## Starting State

    At rest at ``q = start`` (default 0: every link horizontal, along +x). With
    ``random_start=True`` (or ``options={"random_start": True}``) uniform noise of
    ``+-start_noise = (angle rad, rate rad/s)`` is added; with ``random_target=True`` the target is
    drawn uniformly in ``target_range`` (default ``((-1.5, -0.5), (0.0, 1.2))``). ``options`` may also
    give ``q``, ``qd`` and ``target`` for that episode, and ``disturbance``, which replaces the
    constructor's schedule from that reset on (a vector env shares one schedule across its copies).

    ## Episode End

    Terminated when the state becomes non-finite or a coupling leaves its model's valid range
    (``info["termination_reason"]`` says which; the observation is the last finite state).
    Truncated after 2000 steps (20 s, the time the paper's gains need to settle within 1e-4 rad).

    ## Arguments

    ``gymnasium.make("softrigid/Finger-v0", coupling="linear", model=None, target=None,
    random_start=False, random_target=False, start_noise=(0.1, 0.1), start=None,
    target_range=None, disturbance=None, reward_weights=None, render_mode=None)``

    - ``coupling``: ``"linear"`` (default), ``"distance"``, ``"rejection"``, ``"neo_hookean"``, a
      registered name, or a ``CouplingModel``.
    - ``model``: a ``FingerParams`` or a dict of its fields (``link_mass``, ``joint_stiffness``,
      ``coupling_stiffness``, ``damping``, ``dt``, ``substeps``, ...).
    - ``disturbance``: a list of ``Pulse(joint, start, duration, torque)`` or ``f(t) -> (3,)`` N m.

    ``info`` holds ``t`` (s), ``energy`` (J), ``q_u_eq`` (rad, Theorem 1's equilibrium of the
    target), ``tau`` (applied torque, N m) and the reward terms.

    ## Version History

    - v0: first version.
    """

    robot = FINGER


class FingerVectorEnv(SoftRigidVectorEnv):
    """Native vector version of :class:`FingerEnv` (same arguments, plus ``num_envs``)."""

    robot = FINGER
