"""The emulator's physics: the testbed's multibody model (``softrigid.envs``, with the twin's
effects when given) turned by the first servo's current, unloaded rotors for any further servo, the
lock-step or real-time clock that advances it, and the Present values the devices report from it
through the :class:`Calibration` (and the twin's sensing effects).
A mixin of :class:`~softrigid.hardware.emulator.Emulator`; see ``docs/hardware.md`` (the emulator).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from softrigid.envs.effects import quantize

from ..control_table import (
    CURRENT_UNIT_A,
    REALTIME_TICK_WRAP,
    TICKS_PER_REV,
    VELOCITY_UNIT_RAD_S,
    XM430_MOTOR,
    rad_to_ticks,
)
from .devices import (
    IN_POSITION_PULSES,
    POSITION_MODES,
    PULSES_PER_S_PER_VELOCITY_UNIT,
    SERVO_PERIOD,
    Device,
    Servo,
)


class TestbedPhysics:
    """The physical state (``X``: link angles and rates, ``rotors``, ``t``) and how the servos'
    outputs move it; the lock-step clock (:meth:`_settle` after a goal write,
    :meth:`_before_read` before a read)."""

    def motor_torque(self) -> float:
        """N m on link 1 from the first servo's present current (0 when not driving): through the
        calibration, or with the twin's motor effect through the XM430's torque-current curve."""
        if not self.motor.driving():
            return 0.0
        return self._link_torque(self.motor.current)

    def _link_torque(self, units: float) -> float:
        """N m on link 1 of a current in Goal Current units. The ideal servo: the calibration's
        linear law (so an env with the same calibration reads the truth). With the twin's motor
        effect: the e-Manual's torque-current curve of the XM430, in the calibration's direction
        (the calibration is then only the host's linear reading of it). Both through
        :meth:`Calibration.torque`, the function the hardware env's ``motor_curve=True`` reads
        its applied torque with."""
        fx = self.effects
        return self.calibration.torque(units, None if fx is None else fx.motor)

    def _shown_state(self) -> np.ndarray:
        """(4,) ``[q1, q2, q1', q2']`` as the two encoders report them: the true state, or with
        the twin's sensing effects the state ``latency.steps`` control periods (``lockstep_dt``)
        old, with the sensor noise (drawn from the emulator's generator) and on the encoders'
        grid when it differs from the registers' 4096 ticks per turn."""
        fx = self.effects
        if fx is None or (fx.latency is None and fx.noise is None and fx.encoder is None):
            return self.X[0, :4]
        shown = self.X[0, :4].copy()
        if fx.latency is not None:
            history = self._history
            history.append((self.t, shown))
            due = self.t - fx.latency.steps * self.lockstep_dt + 1e-9
            while len(history) > 1 and history[1][0] <= due:
                history.popleft()
            shown = history[0][1].copy()  # the newest state at least that old (or the oldest)
        if fx.noise is not None:
            std = np.array([fx.noise.angle_std] * 2 + [fx.noise.velocity_std] * 2)
            shown = shown + self._rng.normal(size=4) * std
        if fx.encoder is not None:
            per_rev = np.array([fx.encoder.motor_ticks_per_rev, fx.encoder.link_ticks_per_rev])
            if (per_rev != TICKS_PER_REV).any():
                shown[:2] = quantize(shown[:2], 2 * np.pi / per_rev)
        return shown

    def _raw_ticks(self, servo: Servo) -> int:
        if servo.load == 0:
            return self.calibration.motor_ticks(float(self.X[0, 0]))
        return TICKS_PER_REV // 2 + rad_to_ticks(float(self.rotors[servo.load - 1, 0]))

    def _omega(self, servo: Servo) -> float:
        """The servo's output shaft rate, rad/s, counted in its own direction of rotation."""
        if servo.load == 0:
            return self.calibration.motor_direction * float(self.X[0, 2])
        return float(self.rotors[servo.load - 1, 1])

    def _present_position(self, servo: Servo) -> int:
        return self._raw_ticks(servo) - servo.turn_offset + servo.get("homing_offset")

    def _motor_current(self, servo: Servo) -> float:
        """Goal Current units flowing now: the current modes' target, or the PWM's voltage against
        the back-EMF through the winding resistance."""
        if not servo.driving():
            return 0.0
        if servo.mode == 0:
            return float(servo.get("goal_current"))  # an ideal current loop
        if not servo.uses_pwm():
            return servo.current
        m = XM430_MOTOR
        volts = servo.get("present_input_voltage") / 10 * servo.pwm / 885
        amps = (volts - m["back_emf_v_s_per_rad"] * self._omega(servo)) / m["resistance_ohm"]
        return amps / CURRENT_UNIT_A

    def _torques(self) -> tuple[float, np.ndarray]:
        """N m on link 1 and on each unloaded rotor from the servos' currents now."""
        link = 0.0
        rotors = np.zeros(len(self.rotors))
        c = self.calibration
        for servo in self.motors:
            if not servo.driving():
                continue
            units = self._motor_current(servo)
            if servo.load == 0:
                link = self._link_torque(units)
            else:
                rotors[servo.load - 1] = c.torque_constant * units * CURRENT_UNIT_A
        return link, rotors

    def _integrate(self, seconds: float, steps: int) -> None:
        link, rotor_torques = self._torques()
        u = np.array([[link, self.external_torque]])
        model = self.held_model if self.held else self.model
        model.step(self.X, u, seconds, steps)
        if len(self.rotors):
            h = seconds / steps
            inertia, damping = float(self.params.rotor_inertia), float(self.params.damping[0])
            for _ in range(steps):
                self.rotors[:, 1] += (rotor_torques - damping * self.rotors[:, 1]) / inertia * h
                self.rotors[:, 0] += self.rotors[:, 1] * h

    def _advance(self, seconds: float) -> None:
        """Run the physics (and the servos' control laws) for ``seconds``."""
        if not any(s.moves_by_itself() for s in self.motors):
            steps = int(round(seconds / self.physics_dt))
            if steps <= 0:
                return
            for servo in self.motors:
                servo.control(self._present_position(servo), 0.0, SERVO_PERIOD)
            self._integrate(steps * self.physics_dt, steps)
            self.t += steps * self.physics_dt
            self._pending = 0.0
            self._refresh()
            return
        self._pending += seconds
        periods = int(self._pending / SERVO_PERIOD + 1e-9)
        if periods <= 0:
            return
        self._pending -= periods * SERVO_PERIOD
        h = SERVO_PERIOD / self._substeps
        for _ in range(periods):
            for servo in self.motors:
                velocity = self._omega(servo) / VELOCITY_UNIT_RAD_S
                servo.control(self._present_position(servo), velocity, SERVO_PERIOD)
            for _ in range(self._substeps):
                self._integrate(h, 1)
            self.t += SERVO_PERIOD
        self._refresh()

    def _refresh(self) -> None:
        """Present values from the physical state."""
        tick = int(self.t * 1000) % REALTIME_TICK_WRAP
        c = self.calibration
        shown = self._shown_state()
        for servo in self.motors:
            position = self._present_position(servo)
            omega = self._omega(servo)
            velocity = int(round(omega / VELOCITY_UNIT_RAD_S))
            if servo.load == 0:
                offset = servo.get("homing_offset") - servo.turn_offset
                position = c.motor_ticks(float(shown[0])) + offset
                velocity = c.motor_velocity_units(float(shown[2]))
            units = self._motor_current(servo)
            m = XM430_MOTOR
            if servo.driving() and servo.uses_pwm():
                pwm = servo.pwm
            elif servo.driving():
                volts = (
                    units * CURRENT_UNIT_A * m["resistance_ohm"] + m["back_emf_v_s_per_rad"] * omega
                )
                pwm = max(
                    -885.0, min(885.0, volts / (servo.get("present_input_voltage") / 10) * 885)
                )
            else:
                pwm = 0.0
            servo.set("present_position", position)
            servo.set("present_velocity", velocity)
            servo.set("present_current", int(round(units)))
            servo.set("present_pwm", int(round(pwm)))
            servo.set("realtime_tick", tick)
            servo.set("moving", int(abs(velocity) > servo.get("moving_threshold")))
            if servo.mode in POSITION_MODES:
                ongoing = servo.traj_pos != servo.get("goal_position") or servo.traj_vel != 0
                in_position = abs(servo.get("goal_position") - position) <= IN_POSITION_PULSES
                status = (
                    servo.profile_type | (0x02 if ongoing else 0) | (0x01 if in_position else 0)
                )
                servo.set("moving_status", status if servo.driving() else 0)
                servo.set("position_trajectory", int(round(servo.traj_pos)))
                servo.set(
                    "velocity_trajectory",
                    int(round(servo.traj_vel / PULSES_PER_S_PER_VELOCITY_UNIT)),
                )
            else:
                servo.set("moving_status", 0)
                servo.set(
                    "velocity_trajectory", int(round(servo.vel_traj)) if servo.mode == 1 else 0
                )
        e = self.encoder
        if e is not None:
            e.set("realtime_tick", tick)
            if not e.get("magnet_status"):
                q2, qd2 = float(shown[1]), float(shown[3])
                e.set("present_position", c.encoder_ticks(q2) - e.turn_offset)
                e.set(
                    "present_velocity",
                    c.encoder_velocity_units(qd2) if self.encoder_velocity else 0,
                )

    def _settle(self) -> None:
        """After a packet's writes: a goal write ends a lock-step control cycle."""
        if not self._goal_written:
            return
        self._goal_written = False
        if self.mode == "lockstep":
            self._advance(self.lockstep_dt)
            self._fresh = True
        else:
            self._refresh()

    def _before_read(self, devices: Iterable[Device]) -> None:
        """A read of a servo that follows no goal write is a lock-step cycle of a servo that moves
        by itself."""
        if self.mode != "lockstep" or not any(isinstance(d, Servo) for d in devices):
            return
        if self._fresh:
            self._fresh = False
        elif any(s.moves_by_itself() for s in self.motors):
            self._advance(self.lockstep_dt)
