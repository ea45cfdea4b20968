"""``softrigid/Flipper-v0``: rigid rays in a soft fin, one actuated ray, regulation or tracking."""

from __future__ import annotations

import math
from typing import Any

from .env_spec import RobotSpec
from .robot_params import FlipperParams
from .single_env import SoftRigidEnv
from .task import Task
from .vector_env import SoftRigidVectorEnv

__all__ = ["FLIPPER", "FlipperEnv", "FlipperVectorEnv"]

REGULATE = Task(kind="regulate", default_target=(0.6,), target_low=(0.0,), target_high=(0.9,))


def _track_task(frequency: float, reference: Any) -> Task:
    if (
        isinstance(frequency, bool)
        or not isinstance(frequency, (int, float))
        or not (math.isfinite(frequency) and frequency > 0)
    ):
        raise ValueError(f"frequency={frequency!r}: expected a tracking frequency in Hz > 0")
    if reference is not None and not callable(reference):
        raise TypeError(f"reference={reference!r}: expected None or a callable t -> qbar_a (rad)")
    return Task(
        kind="track",
        default_target=(0.5,),
        target_low=(0.2,),
        target_high=(0.7,),
        frequency=float(frequency),
        reference=reference,
    )


def _flipper_task(params: FlipperParams, options: dict[str, Any]) -> tuple[Task, dict[str, Any]]:
    task = options.pop("task", "regulate")
    frequency = options.pop("frequency", None)
    reference = options.pop("reference", None)
    if task == "regulate":
        if reference is not None or frequency is not None:
            what = "reference" if reference is not None else "frequency"
            raise ValueError(f"{what}= is for task='track'; regulation holds target")
        return REGULATE, {}
    if task == "track":
        return _track_task(0.5 if frequency is None else frequency, reference), {}
    raise ValueError(f"task={task!r} is not a flipper task; choose 'regulate' or 'track'")


#: What the flipper's env adds: its parameters, and the choice of regulation or tracking.
FLIPPER = RobotSpec(
    name="FlipperEnv",
    params_cls=FlipperParams,
    task=_flipper_task,
    extra_options=("task", "frequency", "reference"),
)


class FlipperEnv(SoftRigidEnv):
    """
    ## Description

    The flipper of the paper's Fig. 1c, simulated in its Fig. 4: a rigid skeleton of ``n_rays``
    rays (default 3, at rest angles +0.35, 0, -0.35 rad), each a chain of ``links_per_ray`` links
    (default 2), fanning from one base in a horizontal plane (no gravity), embedded in a soft fin.
    A coupling element joins corresponding links of neighbouring rays, on their absolute
    orientations. The only actuator drives the leading ray's proximal joint (``q_a = q[0]``); the
    other joints are unactuated. Tasks: ``task="regulate"`` holds ``qbar_a`` (default 0.6 rad);
    ``task="track"`` follows ``qbar_a(t) = target * sin(2 pi frequency t)`` (default
    ``0.5 sin(pi t)``) or ``reference(t)``. Defaults are this project's (the paper gives none).

    ## Action Space

    ``Box(-torque_limit, torque_limit, (1,), float64)``: the torque in N m on joint 0.

    ## Observation Space

    ``Box(-inf, inf, (2n + g,), float64)`` with ``n = n_rays * links_per_ray`` joints, ordered ray
    by ray (leading ray first), proximal to distal:

    | index | observation | unit |
    |---|---|---|
    | 0 .. n-1 | joint angles ``q`` (proximal: to the +x axis; distal: to the parent link) | rad |
    | n .. 2n-1 | joint velocities ``q'`` | rad/s |
    | 2n | regulate: ``qbar_a``; track: ``qbar_a(t)`` | rad |
    | 2n+1, 2n+2 | track only: ``sin(2 pi f t)``, ``cos(2 pi f t)`` (the reference phase) | - |

    With the defaults ``n = 6``: 13 entries (regulate) or 15 (track).

    ## Rewards

    ``-(w_error (q_a - qbar_a(t))^2 + w_velocity |q'|^2 + w_torque (tau / torque_limit)^2)``,
    terms in ``info``; weights ``reward_weights``.

    ## Starting State

    At rest in the rest pose (``start``, default the rays' rest angles). ``random_start``,
    ``random_target`` (regulate: ``qbar_a`` in ``[0, 0.9]``; track: the amplitude in
    ``[0.2, 0.7]``), ``start_noise`` and the reset ``options`` work as in ``Finger-v0``.

    ## Episode End

    Termination on a non-finite state or a coupling outside its valid range (reason in
    ``info["termination_reason"]``); truncation after 1000 steps (10 s).

    ## Arguments

    ``gymnasium.make("softrigid/Flipper-v0", task="regulate", coupling="linear", model=None,
    target=None, frequency=0.5, reference=None, random_start=False, random_target=False,
    start_noise=(0.1, 0.1), start=None, target_range=None, disturbance=None,
    reward_weights=None, render_mode=None)``; ``model`` is a ``FlipperParams`` or a dict of its
    fields (``n_rays``, ``links_per_ray``, ``ray_angles``, ``link_length``, ...).

    ## Version History

    - v0: first version.
    """

    robot = FLIPPER


class FlipperVectorEnv(SoftRigidVectorEnv):
    """Native vector version of :class:`FlipperEnv` (same arguments, plus ``num_envs``)."""

    robot = FLIPPER
