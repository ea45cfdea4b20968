"""``softrigid/TestbedHardware-v0``: the real two-link testbed over the official ``dynamixel-sdk``.

Same observation and action spaces as ``Testbed-v0`` (``task="regulate"``) or ``TestbedForce-v0``
(``task="force"``), so a policy that runs in simulation runs on the device unchanged. The bus: one
XM430-W350 (default ID 1) in current control on link 1, the encoder board (default ID 2) on link 2;
see ``docs/hardware.md``.

Each ``step(action)``: the torque is checked (finite), limited (``torque_limit``, and to zero in the
direction that would push link 1 past ``angle_limits``), turned into Goal Current units through the
calibration, sync-written; the env waits for the control period (``control_hz``, 0 = no wait;
overruns are counted in ``info``), then one sync read of addresses 64-135 of both devices gives
torque enable, hardware error status (70), bus watchdog (98), present current, velocity and
position, and the encoder board's magnet status. Values are converted (signed, units, calibration);
the encoder velocity is the board's, or a filtered difference of its position when the board gives
none. A failed read is retried (``retries``); a fault that cannot be retried — a hardware error bit,
the magnet lost, a tripped watchdog, torque found off, a device that stays silent — disables torque
and raises :class:`HardwareError` saying what happened and what to check. So does any exception,
Ctrl-C included, inside ``step`` and ``reset``, and an action that is not one finite torque (a NaN
from a policy): torque off, ``ValueError``. Torque off is confirmed by a fresh read; when it cannot
be, the exception and a ``TorqueNotConfirmedWarning`` say so. ``close()``, program exit
(``atexit``), SIGTERM and SIGHUP (``safety.py``) disable torque too. The port is locked while the env
holds it: a second env or program gets a clear error naming the holder. Every argument, and the
log folder's writability, is checked before the first byte goes on the bus. Every step is appended
to a trial-log CSV and flushed, so a crash loses at most the last step; a log file
is never overwritten.

This module is the env's side (its arguments are checked by
:class:`~softrigid.hardware.config.HardwareConfig`): the calibration from device units to rad and N
m, the torque and angle limits, pacing, homing (``reset``), the task (``TESTBED_TASKS`` of the
simulated testbed), the reward (the step contract's ``reward_terms``) and the trial log. Everything
said to the devices, and the fault policy, is :class:`~softrigid.hardware.bus.TestbedBus`
(``bus.py``).
"""

from __future__ import annotations

import atexit
import math
import os
import pathlib
import time
import warnings
import weakref
from collections.abc import Mapping
from dataclasses import fields
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from softrigid.envs.equilibrium import static_contact_force, unactuated_equilibrium
from softrigid.envs.multibody import MultibodyModel
from softrigid.envs.observation_layout import ObservationLayout
from softrigid.envs.robot_params import TestbedParams
from softrigid.envs.step_contract import reward_terms

from . import safety
from .bus import (
    HardwareConnectionError,
    HardwareError,
    PortInUseError,
    Status,
    TestbedBus,
    TorqueNotConfirmedWarning,
    WatchdogOffWarning,
)
from .config import HardwareConfig
from .control_table import REALTIME_TICK_WRAP
from .trial_log import TrialLog

__all__ = ["TestbedHardwareEnv", "HardwareError", "HardwareConnectionError"]

#: s between two writes after which a step with the bus watchdog off warns (the default watchdog).
PAUSE_WARNING_S = 0.1
#: the config's fields the env shows as attributes of the same name (``env.control_hz``, ...)
_CONFIG_VIEWS = (
    "angle_limits",
    "control_hz",
    "period",
    "current_limit",
    "watchdog_ms",
    "retries",
    "encoder_velocity",
    "velocity_cutoff_hz",
    "start",
    "compensate_friction",
    "target",
    "motor_id",
    "encoder_id",
    "baudrate",
)
#: the bus's options, each the env's attribute of that name
_BUS_OPTIONS = ("baudrate", "motor_id", "encoder_id", "current_limit", "watchdog_ms", "retries")
_LOG_COLUMNS = ("step", "goal_current", "present_current", "overrun", "retries", "target")


class TestbedHardwareEnv(gym.Env[NDArray[np.float64], NDArray[np.float64]]):
    """
    ## Description

    The paper's testbed itself (module docstring): link 1 on a Dynamixel XM430-W350-T in current
    control, link 2 free with a magnetic encoder board on the same bus. The task and spaces are
    those of ``Testbed-v0`` (``task="regulate"``) or ``TestbedForce-v0`` (``task="force"``; the
    force is not measured, as in the paper's sensorless experiment).

    ## Action Space

    ``Box(-torque_limit, torque_limit, (1,), float64)``: the torque on link 1 in N m.

    ## Observation Space

    ``Box(-inf, inf, (5,), float64)``: ``[q1, q2, q1', q2', goal]`` in rad, rad/s, and the goal
    ``qbar_a`` (rad) or ``F_d`` (N), as in the simulated envs.

    ## Rewards

    As ``Testbed-v0``, from the one step contract (``softrigid.envs.step_contract.reward_terms``):
    ``-w_error e^2 - w_velocity |q'|^2 - w_torque (tau / torque_limit)^2``, with the terms in
    ``info`` (``reward_error``, ``reward_velocity``, ``reward_torque``). The force task's error
    uses the coupling-estimated force, since no sensor is read.

    ## Starting State

    ``reset()`` drives link 1 to ``start`` (rad) with a PD in current mode, waits until both links
    are still, and returns the first observation.

    ## Episode End

    Truncation by ``max_episode_steps`` (2000 = 10 s at 200 Hz). A fault raises
    :class:`HardwareError` after disabling torque (module docstring); so does a non-finite
    action (``ValueError``). ``reset()`` starts again.

    ## Arguments

    ``gymnasium.make("softrigid/TestbedHardware-v0", port="/dev/ttyUSB0", baudrate=1_000_000,
    motor_id=1, encoder_id=2, calibration=None, task="regulate", target=None, control_hz=200.0,
    torque_limit=None, angle_limits=(-2.5, 2.5), current_limit=1193, watchdog_ms=100, retries=3,
    encoder_velocity="board", velocity_cutoff_hz=None, log="runs/hardware", start=0.0,
    model=None, coupling="linear", compensate_friction=False, reward_weights=None,
    motor_curve=False)``; any other keyword is a ``TypeError`` listing these.

    - ``calibration``: a ``Calibration``, the path of a TOML calibration file, or None (datasheet
      defaults, with a warning).
    - ``model``/``coupling``: the nominal ``TestbedParams`` of this robot for model-based
      controllers (a ``TestbedParams`` or a dict of overrides).
    - ``log``: a folder for ``trial-<time>.csv``, a ``.csv`` path, or None for no log; an
      existing file is never overwritten (``-1``, ``-2``, ... before ``.csv``). Its folder must be
      writable: checked at construction.
    - ``target``: one finite number, inside ``angle_limits`` (rad) or >= 0 (N, ``task="force"``).
    - ``torque_limit``: N m, at most what ``current_limit`` gives through the calibration (a
      larger one is refused); None: the model's limit or that, whichever is smaller. The log,
      ``info["tau"]`` and the reward hold the applied torque (the Goal Current written, through
      the calibration); ``info["tau_commanded"]`` the action after the limits.
    - ``motor_curve``: how a current is read as the applied torque: False, the calibration's
      linear law; True, the XM430's torque-current graph (``softrigid.envs.effects``, the curve
      the emulator's motor follows with ``effects="motor"`` or ``"testbed"``); a ``MotorCurve``
      or a mapping of its parameters. docs/hardware.md, "The applied torque", has the numbers.
    - ``control_hz``: at most what the bus carries at ``baudrate`` (one step's bytes per period:
      503 Hz at 1 Mbps), or 0 for no wait.
    - ``velocity_cutoff_hz``: the low-pass of ``encoder_velocity="filter"``, Hz, at most the
      loop's Nyquist rate (half of ``control_hz``, or of the bus's fastest rate with 0); None:
      20 Hz, or that rate if it is lower.
    - ``watchdog_ms``: the servo's bus watchdog (0: off, with a ``WatchdogOffWarning``); with
      ``retries > 0`` it must outlast one try's wait for the replies (refused otherwise).
    - ``reward_weights``: a dict overriding any of the reward's weights ``error`` (1.0),
      ``velocity`` (0.01) and ``torque`` (0.001), each a number >= 0, as in the simulated envs; a
      bad one is a ``ValueError``/``TypeError`` at construction, before the bus is opened.

    ## Version History

    - v0: first version.
    """

    metadata = {"render_modes": [], "render_fps": 200}

    def __init__(
        self,
        port: str = "/dev/ttyUSB0",
        *,
        baudrate: int = 1_000_000,
        motor_id: int = 1,
        encoder_id: int = 2,
        calibration: Any = None,
        task: str = "regulate",
        target: Any = None,
        control_hz: float = 200.0,
        torque_limit: float | None = None,
        angle_limits: tuple[float, float] = (-2.5, 2.5),
        current_limit: int = 1193,
        watchdog_ms: int = 100,
        retries: int = 3,
        encoder_velocity: str = "board",
        velocity_cutoff_hz: float | None = None,
        log: str | os.PathLike | None = "runs/hardware",
        start: float = 0.0,
        model: Any = None,
        coupling: Any = "linear",
        compensate_friction: bool = False,
        reward_weights: Mapping[str, float] | None = None,
        motor_curve: Any = False,
        render_mode: str | None = None,
        **unexpected: Any,
    ) -> None:
        # Every argument is checked here, before the first byte goes on the bus.
        if unexpected:
            accepted = ("port", *(f.name for f in fields(HardwareConfig) if f.name != "port"))
            raise TypeError(
                f"TestbedHardware-v0 got unexpected argument(s) "
                f"{', '.join(map(repr, sorted(unexpected)))}; accepted: {', '.join(accepted)}, "
                "render_mode"
            )
        if render_mode is not None:
            raise ValueError("TestbedHardware-v0 has no render modes (watch the robot)")
        config = HardwareConfig(
            port=port,
            baudrate=baudrate,
            motor_id=motor_id,
            encoder_id=encoder_id,
            calibration=calibration,
            task=task,
            target=target,
            control_hz=control_hz,
            torque_limit=torque_limit,
            angle_limits=angle_limits,
            current_limit=current_limit,
            watchdog_ms=watchdog_ms,
            retries=retries,
            encoder_velocity=encoder_velocity,
            velocity_cutoff_hz=velocity_cutoff_hz,
            log=log,
            start=start,
            model=model,
            coupling=coupling,
            compensate_friction=compensate_friction,
            reward_weights=reward_weights,
            motor_curve=motor_curve,
        )
        self.config = config
        self.reward_weights = config.reward_weights
        self.calibration = config.calibration
        self._params = config.model
        self._coupling = config.coupling
        self._model = self._params.build(config.coupling)
        limit = self.torque_limit = config.torque_limit
        for name in _CONFIG_VIEWS:
            setattr(self, name, getattr(config, name))
        self.task = config.task_spec
        self.port_name = config.port
        self._log_target = config.log
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(5,), dtype=np.float64)
        self.action_space = spaces.Box(-limit, limit, shape=(1,), dtype=np.float64)
        self.render_mode = None
        self.held = False  # set by `softrigid collect` when a person holds link 2
        self.trial = -1
        self.fault: str | None = None
        self._bus: TestbedBus | None = None
        self._torque_limits = np.array([limit])
        self._log: TrialLog | None = None
        self._t0 = time.perf_counter()
        self._deadline: float | None = None
        self._state = np.zeros(4)
        self._last_pos2: tuple[float, int] | None = None
        self._last_write: float | None = None  # perf_counter of the last Goal Current written
        self.steps = 0
        self.overruns = 0
        self._eq: tuple[float, NDArray] | None = None
        self._log_path_text: str | None = None
        self._warm_up()  # raises for a target without an equilibrium, before the bus is opened
        self._connect_later = False
        try:
            self._connect()
        except PortInUseError as err:
            if err.pid != os.getpid():
                raise
            # Another env of this process drives this port (check_env's close check makes a second
            # env, a notebook cell run twice does too): this one opens it at reset(), which raises
            # the same error while the other is open. It never writes to the other's servo.
            self._connect_later = True
            warnings.warn(f"{err}; this env will open the port at reset() instead", stacklevel=2)
        # Last lines of defence for a program that dies without close(): torque off at exit, and
        # on SIGTERM / SIGHUP (safety.py; Ctrl-C is a KeyboardInterrupt, handled in step/reset).
        ref = weakref.ref(self)
        atexit.register(lambda: (env := ref()) is not None and env.close())
        safety.register(self)

    # ------------------------------------------------------------------ what controllers read
    @property
    def model(self) -> MultibodyModel:
        """The nominal model of this robot (from ``model=`` and ``coupling=``)."""
        return self._model

    @property
    def params(self) -> TestbedParams:
        return self._params

    @property
    def coupling(self) -> Any:
        return self._coupling

    @property
    def dt(self) -> float:
        return self.period if self.period > 0 else 0.005

    @property
    def observation_layout(self) -> ObservationLayout:
        """The same layout as ``Testbed-v0``'s (:class:`~softrigid.envs.ObservationLayout`)."""
        return ObservationLayout(
            n=2,
            actuated=(0,),
            unactuated=(1,),
            goal_dim=1,
            task=self.task.kind,
            dt=float(self.dt),
            torque_limit=(float(self.torque_limit),),
        )

    @property
    def log_path(self) -> pathlib.Path | None:
        return None if self._log is None else self._log.path

    @property
    def bus(self) -> TestbedBus | None:
        """The :class:`~softrigid.hardware.bus.TestbedBus` (None once closed)."""
        return self._bus

    # ------------------------------------------------------------------ the bus
    def _connect(self) -> None:
        options = {name: getattr(self, name) for name in _BUS_OPTIONS}
        self._bus = TestbedBus(self.port_name, **options)

    def disable_torque(self) -> bool:
        """Goal current 0 and torque off, trying a few times; True when the servo confirmed."""
        return False if self._bus is None else self._bus.disable_torque()

    def reboot_motor(self) -> None:
        """REBOOT the servo (clears a hardware error); check the cause first."""
        self._live_bus().reboot_motor()

    def _live_bus(self) -> TestbedBus:
        if self._bus is None and self._connect_later:
            self._connect()  # PortInUseError while the other env of this process holds it
            self._connect_later = False
        if self._bus is None:
            raise HardwareError("the env is closed (its port too); make a new one")
        return self._bus

    def _send_torque(self, tau: float) -> tuple[float, float, int]:
        """Limit the torque, add the friction compensation, write it: ``(commanded, applied,
        goal current)``. ``commanded`` is the torque after the env's limits; ``applied`` is what
        the Goal Current actually written gives through the calibration, or the motor curve with
        ``motor_curve`` (after the bus's clamp to the Current Limit and the 2.69 mA resolution):
        the motor's torque on link 1, the friction compensation included when it is on."""
        q1, qd1 = self._state[0], self._state[2]
        tau = min(max(tau, -self.torque_limit), self.torque_limit)
        lo, hi = self.angle_limits
        if (q1 >= hi and tau > 0) or (q1 <= lo and tau < 0):
            tau = 0.0  # never push further past an angle limit
        command = tau
        if self.compensate_friction:
            c = self.calibration
            command += c.friction_viscous * qd1 + c.friction_coulomb * np.sign(qd1)
            command = min(max(command, -self.torque_limit), self.torque_limit)
            if (q1 >= hi and command > 0) or (q1 <= lo and command < 0):
                # the compensation pushes along the motion: past a limit it alone drove the
                # link turns beyond it (a calibration's friction larger than the joint's)
                command = 0.0
        self._last_write = time.perf_counter()
        units = self._bus.write_goal_current(self.calibration.current_units(command))
        return tau, self.calibration.torque(units, self.config.motor_curve), units

    def _warn_if_paused(self) -> None:
        """With the bus watchdog off nothing stops the motor between steps: say so when a step
        comes :data:`PAUSE_WARNING_S` or more after the last write."""
        if self.watchdog_ms or self._last_write is None or self.period > PAUSE_WARNING_S:
            return
        gap = time.perf_counter() - self._last_write
        if gap >= PAUSE_WARNING_S:
            warnings.warn(
                f"the motor kept its last torque for {gap:.2f} s between two steps with the bus "
                "watchdog off (watchdog_ms=0): nothing on the servo stops it while the program "
                "pauses; give watchdog_ms > 0",
                WatchdogOffWarning,
                stacklevel=3,
            )

    def _observe(self) -> Status:
        """Read both devices (the bus raises on a fault); the state in rad, rad/s from them."""
        status = self._bus.read()
        motor, encoder = status.motor, status.encoder
        c = self.calibration
        q2 = c.encoder_angle(encoder["present_position"])
        if self.encoder_velocity == "board":
            dq2 = c.encoder_velocity(encoder["present_velocity"])
        else:
            dq2 = self._filtered_velocity(q2, encoder["realtime_tick"])
        self._state = np.array(
            [
                c.motor_angle(motor["present_position"]),
                q2,
                c.motor_velocity(motor["present_velocity"]),
                dq2,
            ]
        )
        return status

    def _filtered_velocity(self, q2: float, tick: int) -> float:
        previous = self._last_pos2
        self._last_pos2 = (q2, tick)
        if previous is None:
            return 0.0
        dt = ((tick - previous[1]) % REALTIME_TICK_WRAP) / 1000.0
        if dt <= 0:
            return self._state[3]
        raw = (q2 - previous[0]) / dt
        alpha = 1.0 - math.exp(-2 * math.pi * self.velocity_cutoff_hz * dt)
        return float(self._state[3] + alpha * (raw - self._state[3]))

    def _wait(self) -> bool:
        """Sleep to the next control deadline; True when the deadline had already passed."""
        now = time.perf_counter()
        if self._deadline is None or self.period == 0:
            self._deadline = now + self.period
            return False
        overrun = now > self._deadline
        if overrun:
            self._deadline = now + self.period  # do not try to catch up
        else:
            while time.perf_counter() < self._deadline:
                remaining = self._deadline - time.perf_counter()
                if remaining > 0.002:
                    time.sleep(remaining - 0.001)
            self._deadline += self.period
        return overrun

    # ------------------------------------------------------------------ safety wrapper
    def _fail(self, err: BaseException) -> bool:
        """Torque off (confirmed by a fresh read), the log closed, the env stopped; when torque
        off cannot be confirmed, the exception says so and a warning is issued. True when
        confirmed."""
        self.fault = f"{type(err).__name__}: {err}"
        confirmed = self.disable_torque()
        if self._log is not None:
            self._log.close()
        if not confirmed and self._bus is not None:
            note = (
                f"TORQUE OFF NOT CONFIRMED: the servo (ID {self.motor_id} on {self.port_name}) did not "
                "confirm Torque Enable = 0 after the fault; the motor may still be driving: cut its power"
            )
            # Said once: in the message of a HardwareError (the CLI prints it as one line), else
            # as a warning (a Ctrl-C or a bad action does not carry it); close() says it no more.
            if isinstance(err, HardwareError) and err.args:
                err.args = (f"{err.args[0]}. {note}", *err.args[1:])
            else:
                warnings.warn(note, TorqueNotConfirmedWarning, stacklevel=3)
                if hasattr(err, "add_note"):
                    err.add_note(note)
            self._bus.torque_off_reported = True
        return confirmed

    # ------------------------------------------------------------------ gymnasium API
    def _obs(self) -> NDArray[np.float64]:
        s = self._state
        return np.array([s[0], s[1], s[2], s[3], self.target])

    def _warm_up(self) -> None:
        """Call the nominal model's functions the loop uses once, before the bus is opened: the
        first call loads compiled kernels (numba's cache) and can take longer than the bus
        watchdog, and a target the model has no equilibrium for is an error now, not at reset()."""
        self._model.elastic_force(np.zeros(2))
        if self.task.kind == "force":
            self._estimated_force()
        else:
            try:
                self._q_u_eq()
            except Exception as err:
                raise ValueError(
                    f"target={self.target!r}: the nominal model has no equilibrium for it ({err})"
                ) from err

    def _estimated_force(self) -> float:
        """The contact force the nominal model reads from the coupling (no sensor on the bus)."""
        return float(
            static_contact_force(self._model, self._state[:2], 1, self._params.contact_radius)
        )

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"target", "random_target", "start"})
        if unknown:
            raise ValueError(
                f"reset options {', '.join(map(repr, unknown))} are not understood; accepted: target, random_target, start"
            )
        # the options are checked before anything moves
        if "target" in options:
            target = self.config.checked_target(options["target"])
        elif options.get("random_target"):
            target = float(
                self.np_random.uniform(self.task.target_low[0], self.task.target_high[0])
            )
        else:
            target = self.target
        start = self.config.checked_start(options.get("start", self.start))
        bus = self._live_bus()
        try:
            self.target = target
            self._q_u_eq()
            self.fault = None
            self.trial += 1
            self._open_log()  # before anything moves: a log that cannot be written stops here
            bus.enable_torque()
            self._observe()
            self._go_to(start)
            self.steps = 0
            self.overruns = 0
            self._t0 = time.perf_counter()
            self._deadline = None
            return self._obs(), {
                "t": 0.0,
                "q_u_eq": self._q_u_eq(),
                "log_path": str(self.log_path) if self._log else None,
            }
        except BaseException as err:
            self._fail(err)
            raise

    def _go_to(self, angle: float) -> None:
        """A PD in current mode to ``angle`` (rad) until both links are still for ``settle_s``.
        Paced (``control_hz > 0``) the times are the wall clock's, so steps that overrun their
        period cannot stretch the homing; unpaced they are counted in the nominal 5 ms a step (a
        lock-step emulator's run stays the same bit for bit)."""
        kp, kd = 0.5, 0.03  # N m/rad, N m s/rad: soft, the move need not be fast
        tol, still = 0.02, 0.05  # rad from angle, rad/s on both links: "there"
        settle_s, timeout_s = 0.3, 10.0  # s there and still; s before the reset gives up
        period, paced = self.dt, self.period > 0
        began = time.perf_counter()
        quiet, steps, still_since = 0, 0, 0.0
        while (time.perf_counter() - began if paced else steps * period) < timeout_s:
            q1, q2, dq1, dq2 = self._state
            # the coupling's pull on link 1 is compensated with the measured q2 (the paper's feedback form)
            q = np.array([angle, q2])
            hold = float(self._model.elastic_force(q)[0])
            self._send_torque(hold + kp * (angle - q1) - kd * dq1)
            self._wait()
            self._observe()
            steps += 1
            if (
                abs(self._state[0] - angle) < tol
                and abs(self._state[2]) < still
                and abs(self._state[3]) < still
            ):
                quiet += 1
                if paced:
                    now = time.perf_counter()
                    still_since = now - period if quiet == 1 else still_since
                    if now - still_since >= settle_s:
                        return
                elif quiet * period >= settle_s:
                    return
            else:
                quiet = 0
        c = self.calibration
        # the compensation is a negative damping and a push along the motion: larger than the
        # joint's real friction it drives the link, whatever the zero and direction are
        suspects = (
            f"the friction compensation first (compensate_friction=True adds friction_viscous="
            f"{c.friction_viscous} N m s/rad * q1' + friction_coulomb={c.friction_coulomb} N m * "
            "sign(q1'): more than the joint's real friction drives the link; try "
            "compensate_friction=False), then the calibration (zero, direction, torque constant)"
            if self.compensate_friction and (c.friction_viscous or c.friction_coulomb)
            else "the calibration (zero, direction, torque constant)"
        )
        raise HardwareError(
            f"reset: link 1 did not settle at {angle:.3f} rad within {timeout_s} s "
            f"(q = {self._state[:2].round(3).tolist()}); check {suspects} and that nothing blocks "
            "the links"
        )

    def _open_log(self) -> None:
        if self._log_target is None:
            return
        if self._log is None or self._log.closed:
            target = self._log_target
            base = (
                target
                if target.suffix == ".csv"
                else target / f"trial-{time.strftime('%Y%m%d-%H%M%S')}.csv"
            )
            # never overwrite an earlier log (a run after a fault, another env in the same
            # second): trial-T.csv, trial-T-1.csv, trial-T-2.csv, ..., created exclusively
            k = 0
            while True:
                path = base if k == 0 else base.with_name(f"{base.stem}-{k}.csv")
                try:
                    self._log = TrialLog(path, extra_columns=_LOG_COLUMNS, exclusive=True)
                    break
                except FileExistsError:
                    k += 1
            self._log_path_text = str(path)
            print(f"TestbedHardware-v0: logging every step to {path}")

    def _q_u_eq(self) -> NDArray:
        """Theorem 1's equilibrium of the target on the nominal model (cached per target)."""
        if self.task.kind == "force":
            return np.array([np.nan])
        if self._eq is None or self._eq[0] != self.target:
            self._eq = (self.target, unactuated_equilibrium(self._model, np.array([self.target])))
        return self._eq[1].copy()

    def step(
        self, action: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        if self.fault is not None:
            raise HardwareError(
                f"the env stopped after a fault ({self.fault}); call reset() to try again"
            )
        if self._bus is None and not self._connect_later:
            raise HardwareError("the env is closed (its port too); make a new one")
        raw = np.asarray(action)
        if raw.dtype.kind not in "iuf":
            # as the sim envs: a bool is not a torque (True was taken as 1 N m), nor is a string
            err = ValueError(
                f"action {action!r} has dtype {raw.dtype}; expected one finite torque in N m: "
                "torque is off and the env stopped; call reset() to go on"
            )
            self._fail(err)
            raise err
        try:
            a = np.asarray(raw, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            a = np.array([])
        if a.shape != (1,) or not math.isfinite(a[0]):
            # A policy that outputs NaN has failed: stop the motor rather than hold the last torque.
            err = ValueError(
                f"action {action!r} is not one finite torque in N m: torque is off and the env "
                "stopped; call reset() to go on"
            )
            self._fail(err)
            raise err
        try:
            self._warn_if_paused()
            tau, applied_tau, units = self._send_torque(float(a[0]))  # Python floats from here on
            overrun = self._wait()
            status = self._observe()
            self.steps += 1
            self.overruns += int(overrun)
            t = time.perf_counter() - self._t0 if self.period == 0 else self.steps * self.period
            if self._log is not None:
                s = self._state
                self._log.write(
                    t=t,
                    q1=s[0],
                    q2=s[1],
                    dq1=s[2],
                    dq2=s[3],
                    tau=applied_tau,
                    held=int(self.held),
                    trial=self.trial,
                    step=self.steps,
                    goal_current=units,
                    present_current=status.motor["present_current"],
                    overrun=int(overrun),
                    retries=status.retries,
                    target=self.target,
                )
            obs = self._obs()
            s = self._state
            if self.task.kind == "force":
                err = self._estimated_force() - self.target
            else:
                err = float(s[0]) - self.target
            applied = np.array([[applied_tau]])  # the step contract's batch of one
            terms = reward_terms(
                np.array([[err]]), s[None, 2:], applied, self._torque_limits, self.reward_weights
            )
            r_err, r_vel, r_tau = float(terms[0][0]), float(terms[1][0]), float(terms[2][0])
            info = {
                "t": t,
                "tau": applied[0],
                "tau_commanded": tau,
                "q_u_eq": self._q_u_eq(),
                "overrun": overrun,
                "overruns": self.overruns,
                "retries": status.retries,
                "goal_current": units,
                "reward_error": r_err,
                "reward_velocity": r_vel,
                "reward_torque": r_tau,
                "log_path": self._log_path_text,
            }
            return obs, r_err + r_vel + r_tau, False, False, info
        except BaseException as err:
            self._fail(err)
            if self._bus is None and isinstance(err, AttributeError):
                # close() ran in the middle of this step (a SIGTERM handler that returns, say)
                raise HardwareError("the env was closed during this step; make a new one") from err
            raise

    def close(self) -> None:
        """Torque off (confirmed, or a ``TorqueNotConfirmedWarning``), the port closed and
        unlocked, the trial log closed. Closing twice is fine."""
        self._connect_later = False
        try:
            if self._bus is not None:
                bus, self._bus = self._bus, None
                bus.close()  # torque off first
        finally:
            if self._log is not None:
                self._log.close()
            safety.unregister(self)
