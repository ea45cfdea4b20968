"""``softrigid/Testbed-v0`` and ``softrigid/TestbedForce-v0``: the paper's two-link hardware testbed."""

from __future__ import annotations

from typing import Any

from .env_spec import RobotSpec
from .robot_params import TestbedParams
from .single_env import SoftRigidEnv
from .task import Task
from .vector_env import SoftRigidVectorEnv

__all__ = [
    "TESTBED_TASKS",
    "TESTBED",
    "TESTBED_FORCE",
    "TestbedEnv",
    "TestbedVectorEnv",
    "TestbedForceEnv",
    "TestbedForceVectorEnv",
]

REGULATE = Task(kind="regulate", default_target=(0.5,), target_low=(-1.0,), target_high=(1.0,))
FORCE = Task(kind="force", default_target=(1.0,), target_low=(0.5,), target_high=(2.0,))
#: The testbed's tasks by name; the hardware env serves the same ones.
TESTBED_TASKS = {"regulate": REGULATE, "force": FORCE}


def _regulate(params: TestbedParams, options: dict[str, Any]) -> tuple[Task, dict[str, Any]]:
    extra = {"clamp": options.pop("clamp", None), "clamp_joint": 1}
    return REGULATE, dict(extra, effects=options.pop("effects", None))


def _force(params: TestbedParams, options: dict[str, Any]) -> tuple[Task, dict[str, Any]]:
    return FORCE, {"walls": (params.force_wall(),), "effects": options.pop("effects", None)}


#: The testbed regulating link 1 (with the optional clamp of link 2).
TESTBED = RobotSpec(
    name="TestbedEnv",
    params_cls=TestbedParams,
    task=_regulate,
    extra_options=("clamp", "effects"),
)
#: The testbed pressing the force sensor's wall.
TESTBED_FORCE = RobotSpec(
    name="TestbedForceEnv", params_cls=TestbedParams, task=_force, extra_options=("effects",)
)

_COMMON_ARGS = """
    - ``coupling``: ``"linear"`` (default), ``"distance"``, ``"rejection"``, ``"neo_hookean"``, a
      registered name, or a ``CouplingModel``.
    - ``model``: a ``TestbedParams`` or a dict of its fields: ``link_length``, ``link_mass``,
      ``joint_stiffness``, ``coupling_stiffness``, ``damping``, ``rotor_inertia``,
      ``torque_limit``, ``dt``, ``substeps``, and the wall's ``wall_angle``, ``contact_radius``,
      ``contact_stiffness``, ``contact_damping``.
    - ``disturbance``: a list of ``Pulse(joint, start, duration, torque)`` or ``f(t) -> (2,)`` N m
      (the paper disturbs the unactuated link: ``Pulse(joint=1, ...)``).
    - ``effects``: None (default, the ideal plant), ``"testbed"`` (the twin's unmodeled effects:
      the XM430's current-to-torque curve and current resolution, friction and stiction at the
      output, gear backlash, the silicone's viscoelasticity, encoder quantization and one control
      period of latency), or a dict of effect name (``motor``, ``friction``, ``backlash``,
      ``viscoelastic``, ``encoder``, ``noise``, ``latency``) to parameter overrides, turning on only
      those; values in ``envs/data/testbed_effects.toml``, equations in docs/models.md. With
      effects, ``info`` adds ``dissipated_energy`` (J) and ``motor_torque`` (N m, delivered).
"""


class TestbedEnv(SoftRigidEnv):
    __doc__ = (
        """
    ## Description

    The paper's hardware testbed (Fig. 1a, section "Experiments") in simulation: two links on one
    base pivot in a horizontal plane (no gravity), link 1 driven by a Dynamixel XM430-W350-T
    (its reflected rotor inertia is part of link 1), link 2 free (it carries an encoder). Both sit
    in silicone: a spring from each link to the base and a coupling element between them,
    ``delta = q1 - q2``. ``q_a = q1``, ``q_u = q2``. The task is to regulate ``q1`` to ``qbar_a``.
    With ``clamp=angle`` link 2 is held at that angle (the paper's "held" identification trials).
    The parameters are documented estimates (``TestbedParams``), to be replaced by calibration.

    ## Action Space

    ``Box(-torque_limit, torque_limit, (1,), float64)``: the motor torque in N m on link 1
    (default limit 2 N m).

    ## Observation Space

    ``Box(-inf, inf, (5,), float64)``:

    | index | observation | unit |
    |---|---|---|
    | 0, 1 | link angles ``q1, q2`` (both to the base's +x axis) | rad |
    | 2, 3 | link velocities ``q1', q2'`` | rad/s |
    | 4 | target ``qbar_a`` | rad |

    ## Rewards

    ``-(w_error (q1 - qbar_a)^2 + w_velocity |q'|^2 + w_torque (tau / torque_limit)^2)``, terms in
    ``info``; weights ``reward_weights``.

    ## Starting State

    At rest at ``q = start`` (default 0); ``random_start``, ``random_target`` (``qbar_a`` in
    ``[-1, 1]`` rad), ``start_noise`` and the reset ``options`` as in ``Finger-v0``.

    ## Episode End

    Termination on a non-finite state or a coupling outside its valid range (reason in
    ``info["termination_reason"]``); truncation after 1000 steps (10 s).

    ## Arguments

    ``gymnasium.make("softrigid/Testbed-v0", coupling="linear", model=None, clamp=None,
    target=None, random_start=False, random_target=False, start_noise=(0.1, 0.1), start=None,
    target_range=None, disturbance=None, reward_weights=None, render_mode=None)``
    """
        + _COMMON_ARGS
        + """
    - ``clamp``: None, or the angle (rad) at which link 2 is held (its velocity stays 0).

    ## Version History

    - v0: first version.
    """
    )

    __test__ = False
    robot = TESTBED


class TestbedForceEnv(SoftRigidEnv):
    __doc__ = (
        """
    ## Description

    The testbed of ``Testbed-v0`` pushing on a rigid force sensor, the paper's "Coupled Force
    Control" experiment: a wall stops link 2 at ``wall_angle`` (default 0.3 rad), touched at
    ``contact_radius`` (default 0.07 m) as a stiff one-sided spring-damper (``contact_stiffness``
    N/m, ``contact_damping`` N s/m, only pushing). The task is to press with the normal force
    ``F_d`` (N) **without sensing it**: the true force is the simulated sensor reading, reported in
    ``info["contact_force"]`` and never in the observation; a controller has to estimate it from the
    coupling (the link angles).

    ## Action Space

    ``Box(-torque_limit, torque_limit, (1,), float64)``: the motor torque in N m on link 1.

    ## Observation Space

    ``Box(-inf, inf, (5,), float64)``:

    | index | observation | unit |
    |---|---|---|
    | 0, 1 | link angles ``q1, q2`` | rad |
    | 2, 3 | link velocities ``q1', q2'`` | rad/s |
    | 4 | desired force ``F_d`` | N |

    ## Rewards

    ``-(w_error (F - F_d)^2 + w_velocity |q'|^2 + w_torque (tau / torque_limit)^2)`` with the true
    force ``F`` in N (the reward may use it; the observation does not); terms in ``info``.

    ## Starting State

    At rest at ``q = start`` (default 0, clear of the wall). ``random_target`` draws ``F_d`` in
    ``[0.5, 2.0]`` N; ``random_start``, ``start_noise`` and the reset ``options`` as in
    ``Finger-v0``.

    ## Episode End

    As ``Testbed-v0``: termination on a non-finite state or a coupling outside its valid range;
    truncation after 1000 steps (10 s).

    ## Arguments

    ``gymnasium.make("softrigid/TestbedForce-v0", coupling="linear", model=None, target=None,
    random_start=False, random_target=False, start_noise=(0.1, 0.1), start=None,
    target_range=None, disturbance=None, reward_weights=None, render_mode=None)``
    """
        + _COMMON_ARGS
        + """
    ``info`` holds ``contact_force`` (N, the sensor reading), ``q_u_eq`` and ``q_a_eq`` (rad, the
    static pose that presses with ``F_d``; NaN for a target no static pose can press with, such
    as a force beyond the bounded torque of the ``rejection`` law), ``energy`` (J, the contact
    potential included), ``t``, ``tau`` and the reward terms.

    ## Version History

    - v0: first version.
    """
    )

    __test__ = False
    robot = TESTBED_FORCE


class TestbedVectorEnv(SoftRigidVectorEnv):
    """Native vector version of :class:`TestbedEnv` (same arguments, plus ``num_envs``)."""

    __test__ = False
    robot = TESTBED


class TestbedForceVectorEnv(SoftRigidVectorEnv):
    """Native vector version of :class:`TestbedForceEnv` (same arguments, plus ``num_envs``)."""

    __test__ = False
    robot = TESTBED_FORCE
