"""Cross-cutting: the hardware layer against bad input and broken links, one table a class of defect: the torque
that is logged and rewarded is the one applied, a torque limit the Current Limit cannot give is
refused, a port that dies mid-run is the project's error with torque off attempted, PINGs at
connect are retried and a failure names what was seen, the watchdog settings are checked, a binary
calibration file and a port that is not a tty get clear messages. Everything through the real
dynamixel-sdk on the emulator's pty; nothing is mocked.
"""

from __future__ import annotations

import csv
import errno
import math
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
import softrigid.envs  # noqa: F401
from hardware_envs import open_env
from softrigid.hardware import (
    Calibration,
    CalibrationError,
    Emulator,
    HardwareConnectionError,
    HardwareError,
    TestbedBus,
    TorqueNotConfirmedWarning,
)
from softrigid.hardware.bus import (
    PING_TRIES,
    PortLostError,
    WatchdogOffWarning,
    _open_hint,
    reply_timeout_ms,
    step_read_timeout_ms,
)

HW = "softrigid/TestbedHardware-v0"


def _env(emu, tmp_path, **kwargs):
    return open_env(emu, **({"log": tmp_path / "log.csv"} | kwargs))


# ---------------------------------------------------------------------------- the applied torque
@pytest.mark.parametrize(
    ("effects", "motor_curve"),
    [(None, False), ("testbed", True), ({"motor": None}, True)],
    ids=["ideal-servo-linear-law", "twin-effects-curve", "twin-motor-curve"],
)
def test_the_log_and_info_hold_the_applied_torque_in_a_clamped_run(tmp_path, effects, motor_curve):
    """current_limit=200 gives at most 200 * 2.69 mA * 1.78 N m/A = 0.958 N m by the linear law
    (0.729 N m by the XM430's graph): the action space and the torque limit become that, and
    every logged and reported torque is what the emulator applies (the Goal Current written,
    through the calibration or, with ``motor_curve=True`` against the twin's effects, the same
    curve the emulator's motor follows), not the action. Through the real dynamixel-sdk."""
    from softrigid.envs.effects import load_effects

    curve = load_effects({"motor": None}).motor if motor_curve else None
    with Emulator(effects=effects) as emulator:
        env = _env(emulator, tmp_path, current_limit=200, motor_curve=motor_curve)
        capacity = abs(Calibration().torque(200, curve))
        assert capacity == pytest.approx(0.729 if motor_curve else 0.958, abs=1e-3)
        assert env.unwrapped.torque_limit == pytest.approx(capacity)
        assert env.action_space.high[0] == pytest.approx(capacity)
        env.reset(seed=0)
        applied, infos = [], []
        actions = [1.5, -1.5, 0.5, 3.0, -0.2, 0.0012, 0.0]
        for action in actions:
            _, reward, _, _, info = env.step(np.array([action]))
            applied.append(emulator.motor_torque())
            infos.append((info, reward))
        env.close()
    for action, torque, (info, reward) in zip(actions, applied, infos):
        assert info["tau"][0] == pytest.approx(torque, abs=1e-12)
        assert info["tau_commanded"] == pytest.approx(min(max(action, -capacity), capacity))
        expected = -0.001 * (torque / capacity) ** 2  # the reward's torque term on the applied
        assert info["reward_torque"] == pytest.approx(expected, rel=1e-12, abs=1e-15)
        terms = info["reward_error"] + info["reward_velocity"] + info["reward_torque"]
        assert reward == pytest.approx(terms)
    assert abs(applied[0]) <= capacity + 1e-12 and applied[2] != 0.5  # clamped, and quantized
    with open(tmp_path / "log.csv") as f:
        logged = [float(row["tau"]) for row in csv.DictReader(f)]
    assert logged == pytest.approx(applied, abs=1e-9)


def test_the_motor_curve_and_the_linear_law_disagree_where_it_matters(tmp_path):
    """Against the twin's motor the linear reading is not what is applied (0.23 N m more at every
    current above the graph's 0.13 A, 0.0012 N m asked gives 0 on the graph): the case
    ``motor_curve=True`` exists for (docs/hardware.md, "The applied torque")."""
    with Emulator(effects={"motor": None}) as emulator:
        env = _env(emulator, tmp_path, motor_curve=False)
        env.reset(seed=0)
        _, _, _, _, info = env.step(np.array([0.5]))
        assert info["tau"][0] - emulator.motor_torque() == pytest.approx(0.231, abs=2e-3)
        env.close()


def test_the_friction_compensation_is_inside_the_applied_torque(emulator, tmp_path):
    """With compensation the motor gives more than the policy asked (and is clamped at the torque
    limit): the log holds the motor's torque, info["tau_commanded"] the policy's."""
    calibration = Calibration(friction_coulomb=0.3)
    env = _env(
        emulator, tmp_path, current_limit=200, calibration=calibration, compensate_friction=True
    )
    env.reset(seed=0)
    env.step(np.array([0.9]))  # link 1 moves forward: 0.9 + 0.3 > 0.958, clamped
    _, _, _, _, info = env.step(np.array([0.9]))
    assert info["tau"][0] == pytest.approx(emulator.motor_torque(), abs=1e-12)
    assert info["tau_commanded"] == pytest.approx(0.9)
    env.close()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"current_limit": 200, "torque_limit": 1.5},
            r"torque_limit=1.5 N m is more than the servo",
        ),
        ({"torque_limit": 1e6}, r"gives at most 5\.71\d N m"),
        (
            {
                "current_limit": 1193,
                "torque_limit": 5.7,
                "calibration": Calibration(torque_offset=0.1),
            },
            r"offset 0.1 N m\); give torque_limit <= 5\.61",
        ),
        ({"current_limit": 0}, r"current_limit=0 .* gives no torque"),
        (
            {"current_limit": 200, "torque_limit": 0.9, "motor_curve": True},
            r"gives at most 0\.729 N m through the XM430's torque-current graph",
        ),
    ],
    ids=["beyond-current-limit", "1e6", "offset-eats-capacity", "no-current", "motor-curve"],
)
def test_a_torque_limit_the_servo_cannot_give_is_refused_before_the_bus(
    emulator, tmp_path, kwargs, message
):
    with pytest.raises(ValueError, match=message):
        _env(emulator, tmp_path, **kwargs)
    assert emulator.packets == 0


# ---------------------------------------------------------------------------- a port that dies
@pytest.mark.parametrize(
    "operation",
    [
        lambda bus: bus.read(),
        lambda bus: bus.write_goal_current(10),
        lambda bus: bus.enable_torque(),
    ],
    ids=["read", "write", "enable"],
)
def test_a_dead_port_is_a_port_lost_error_on_every_operation(operation):
    emu = Emulator()
    emu.start()
    bus = TestbedBus(emu.port, watchdog_ms=0)
    bus.enable_torque()
    emu.stop()  # the far end of the pty is gone, as when `softrigid emulate` is killed
    with pytest.raises(PortLostError, match="stopped working .* unplugged, or the emulator"):
        operation(bus)
    assert bus.port_lost
    assert bus.disable_torque() is False  # attempted once, not confirmed
    with pytest.warns(TorqueNotConfirmedWarning):
        bus.close()


def test_a_port_lost_after_a_confirmed_torque_off_is_no_news_at_close():
    """M14's other repetition: torque confirmed off (after a fault, say) and not enabled since,
    the port then lost: close() cannot confirm again, but the motor is known to be off, so it
    does not warn that it may still be driving. Torque enabled again, the warning is back."""
    for enable_again in (False, True):
        emu = Emulator()
        emu.start()
        bus = TestbedBus(emu.port, watchdog_ms=0)
        bus.enable_torque()
        assert bus.disable_torque() and bus.torque_known_off
        if enable_again:
            bus.enable_torque()
        emu.stop()
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            bus.close()
        loud = [w for w in seen if issubclass(w.category, TorqueNotConfirmedWarning)]
        assert bool(loud) is enable_again


def test_the_env_reports_a_dead_port_once_with_torque_off_attempted(tmp_path):
    """The probe's M14: the lost port is one line, the PortLostError's message with the torque
    off verdict in it; no warning repeats it, neither at the fault nor at close()."""
    emu = Emulator()
    emu.start()
    env = _env(emu, tmp_path)
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.array([0.05]))
    emu.stop()
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        with pytest.raises(HardwareError, match="stopped working") as caught:
            env.step(np.array([0.05]))
        env.close()
    assert isinstance(caught.value, PortLostError)  # not pyserial's or termios' own error
    assert str(caught.value).count("TORQUE OFF NOT CONFIRMED") == 1
    assert "\n" not in str(caught.value)
    assert [w for w in seen if issubclass(w.category, TorqueNotConfirmedWarning)] == []
    with open(tmp_path / "log.csv") as f:
        assert len(list(csv.DictReader(f))) == 3  # the log kept, the completed steps


# ---------------------------------------------------------------------------- PING at connect
def _ping_timeout_s() -> float:
    return reply_timeout_ms(1_000_000, 14) / 1000


@pytest.mark.parametrize(
    ("fault", "message"),
    [
        (lambda e: e.drop_next(1), None),
        (lambda e: e.delay_next(1.5 * _ping_timeout_s()), None),
        (lambda e: e.drop_next(PING_TRIES - 1), None),
        (lambda e: e.silence(1), rf"no answer from the servo \(ID 1\).*no reply to {PING_TRIES}"),
        (
            lambda e: e.set_delay(1.5 * _ping_timeout_s()),
            rf"servo \(ID 1\) answers .* but late: {PING_TRIES} of {PING_TRIES} PING replies",
        ),
        (lambda e: e.corrupt_next(PING_TRIES), r"garbled replies from the servo \(ID 1\)"),
    ],
    ids=["one-dropped", "one-late", "all-but-one-dropped", "silent", "always-late", "corrupt"],
)
def test_ping_at_connect_is_retried_and_a_failure_names_what_was_seen(fault, message):
    with Emulator() as emu:
        fault(emu)
        if message is None:
            bus = TestbedBus(emu.port, watchdog_ms=0)
            bus.close()
            return
        with pytest.raises(HardwareConnectionError, match=message) as caught:
            TestbedBus(emu.port, watchdog_ms=0)
        if "late" in message or "garbled" in message:
            assert "check its power" not in str(caught.value)  # not blamed on power or the ID
        emu.set_delay(0.0)


@pytest.mark.parametrize(
    ("fault", "message"),
    [
        (lambda e: e.drop_next(1), None),
        (lambda e: e.corrupt_next(2), None),
        (lambda e: e.delay_next(1.5 * _ping_timeout_s()), None),
        (lambda e: e.silence(1), r"could not set Bus Watchdog .*no status packet in 4 tries"),
    ],
    ids=["dropped", "corrupt", "late", "silent"],
)
def test_a_write_whose_status_is_lost_is_sent_again(fault, message):
    """The writes of the configuration and of torque on wait for their own status packet and are
    repeated when it is lost (a write sets a value: repeating it is safe), as the reads are."""
    with Emulator() as emu:
        bus = TestbedBus(emu.port, watchdog_ms=1000)
        fault(emu)
        if message is None:
            bus.enable_torque()
            assert emu.torque_enabled and emu.motor.get("bus_watchdog") == 50
        else:
            with pytest.raises(HardwareConnectionError, match=message):
                bus.enable_torque()
            emu.silence(1, False)
        bus.close()
        emu.set_delay(0.0)


# ---------------------------------------------------------------------------- the bus watchdog
def test_watchdog_off_warns_at_construction_and_after_a_pause(emulator, tmp_path):
    import time

    with pytest.warns(WatchdogOffWarning, match="watchdog_ms=0"):
        env = _env(emulator, tmp_path, watchdog_ms=0)
    env.reset(seed=0)
    env.step(np.array([0.05]))
    time.sleep(0.3)  # a pause: the motor keeps its last torque
    with pytest.warns(WatchdogOffWarning, match=r"kept its last torque for 0\.\d\d s"):
        env.step(np.array([0.05]))
    with warnings.catch_warnings():
        warnings.simplefilter("error", WatchdogOffWarning)
        env.step(np.array([0.05]))  # no pause, no warning
    env.close()


def test_retries_that_come_after_the_watchdog_tripped_are_refused(emulator, tmp_path):
    wait = step_read_timeout_ms(1_000_000)  # about 204 ms with the patient SDK of this suite
    below = int(wait) // 20 * 20
    with pytest.raises(
        ValueError, match=rf"retries=3 with watchdog_ms={below}: .* waited {wait:.0f} ms"
    ):
        _env(emulator, tmp_path, watchdog_ms=below, retries=3)
    assert emulator.packets == 0
    with warnings.catch_warnings():
        warnings.simplefilter("error", WatchdogOffWarning)
        _env(emulator, tmp_path, watchdog_ms=below, retries=0).close()  # no retry: accepted
        _env(emulator, tmp_path, watchdog_ms=int(math.ceil(wait)) + 20, retries=3).close()


# ---------------------------------------------------------------------------- files and ports
def test_a_binary_calibration_file_is_a_clear_error(emulator, tmp_path):
    path = tmp_path / "calibration.toml"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe")
    for load in (Calibration.load, lambda p: _env(emulator, tmp_path, calibration=p)):
        with pytest.raises(CalibrationError, match=r"is not a text file \(byte 0x89 at offset 0"):
            load(path)
    with pytest.raises(CalibrationError, match="is not a text file"):
        Emulator(calibration=path)
    assert emulator.packets == 0


@pytest.mark.parametrize(
    ("make", "kind"),
    [
        (lambda tmp: (tmp / "port").write_text("") or tmp / "port", "a regular file"),
        (lambda tmp: tmp, "a folder"),
        (lambda tmp: "/dev/null", "a character device that is not a terminal"),
    ],
    ids=["file", "folder", "dev-null"],
)
def test_a_port_that_is_not_a_tty_gets_no_dialout_hint(tmp_path, make, kind):
    port = make(tmp_path)
    with pytest.raises(HardwareConnectionError, match="is not a serial port") as caught:
        TestbedBus(str(port), watchdog_ms=0)
    assert kind in str(caught.value) and "dialout" not in str(caught.value)


def test_the_dialout_hint_is_for_a_denied_open_only():
    assert "dialout" in _open_hint(PermissionError(errno.EACCES, "Permission denied"))
    assert "dialout" in _open_hint(OSError(errno.EPERM, "Operation not permitted"))
    for code in (errno.ENOENT, errno.ENXIO, errno.EIO, errno.EBUSY):
        assert _open_hint(OSError(code, "x")) == ""


# ---------------------------------------------------------------------------- softrigid calibrate
def test_calibrate_connects_like_the_env_and_checks_its_answers(tmp_path):
    """The walk-through shares the bus's connection: a PING dropped once is retried, a port that
    is not a tty is named as such, and a torque constant that is not a number is refused."""
    from softrigid.hardware.calibration_procedure import calibrate

    with pytest.raises(HardwareConnectionError, match="is not a serial port") as caught:
        calibrate("/dev/null", out=tmp_path / "c.toml", ask=lambda _: "", say=lambda _: None)
    assert "dialout" not in str(caught.value)
    with Emulator() as emu:
        emu.drop_next(1)
        poses = iter([(0.0, 0.0), (0.5, 0.0), (0.5, 0.5)])

        def ask(prompt: str) -> str:
            if prompt == "> ":
                emu.set_state(next(poses))
                return ""
            return "fast"

        with pytest.raises(CalibrationError, match="torque constant 'fast' is not a number"):
            calibrate(emu.port, out=tmp_path / "c.toml", ask=ask, say=lambda _: None)
        assert not emu.torque_enabled
    assert not (tmp_path / "c.toml").exists()


# ---------------------------------------------------------------------------- the second probe
def _calibration_file(tmp_path, **values):
    path = tmp_path / "calibration.toml"
    path.write_text("".join(f"{key} = {value}\n" for key, value in values.items()))
    return path


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        # S11: '' is '.' to pathlib: the log went into the working folder
        (lambda tmp: {"log": ""}, ValueError, r"log='' is an empty path: .* or None \(no log\)"),
        (lambda tmp: {"log": "  "}, ValueError, r"log='  ' is an empty path"),
        # W2: a zero offset no Present Position of this robot can have
        (
            lambda tmp: {"calibration": _calibration_file(tmp, motor_zero=99999999)},
            CalibrationError,
            r"motor_zero=99999999 ticks is not a zero offset .* expected -16384\.\.20479",
        ),
        (
            lambda tmp: {"calibration": _calibration_file(tmp, encoder_zero=-20000)},
            CalibrationError,
            r"calibration file .*: encoder_zero=-20000 ticks is not a zero offset",
        ),
        # U3: faster than the bytes of one step can cross the bus
        (
            lambda tmp: {"control_hz": 1e9},
            ValueError,
            r"control_hz=1e\+09 is faster than the bus: .*199 bytes.* at most 503 Hz",
        ),
        (
            lambda tmp: {"control_hz": 600, "baudrate": 1_000_000},
            ValueError,
            r"control_hz=600 is faster than the bus",
        ),
        # M6: the argument named, the accepted ones listed
        (
            lambda tmp: {"calibration": 5},
            TypeError,
            r"calibration=5: expected a Calibration, the path of a TOML calibration file",
        ),
        (
            lambda tmp: {"bogus": 1},
            TypeError,
            r"unexpected argument\(s\) 'bogus'; accepted: port, baudrate, .*calibration, .*log",
        ),
        (lambda tmp: {"motor_curve": 3}, TypeError, r"motor_curve=3: expected True"),
        (lambda tmp: {"baudrate": 12345}, ValueError, r"baudrate=12345: expected one of 9600, "),
        # probe 3 S12: limits beyond one turn reached the connect
        (
            lambda tmp: {"angle_limits": (-1e9, 1e9)},
            ValueError,
            r"angle_limits=\(-1000000000.0, 1000000000.0\): expected \(low, high\) in rad "
            r"with -3.142 <= low < high <= 3.142 \(one turn\)",
        ),
        (lambda tmp: {"angle_limits": (-2.5, 3.5)}, ValueError, r"<= 3.142 \(one turn\)"),
        (lambda tmp: {"angle_limits": (True, 2.0)}, ValueError, r"True is not a number"),
        (lambda tmp: {"angle_limits": ("-1", "1")}, ValueError, r"'-1' is not a number"),
        # probe 3 S13: True read as 1 rad (start=True was refused)
        (
            lambda tmp: {"target": True},
            ValueError,
            r"target=True is not a number \(a bool\); expected one finite number in rad",
        ),
        (lambda tmp: {"target": np.array([True])}, ValueError, r"is not a number \(a bool\)"),
        (
            lambda tmp: {"task": "force", "target": True},
            ValueError,
            r"target=True is not a number \(a bool\); expected one finite number in N",
        ),
        # probe 4 row 1: a force no pose presses the wall with ran (q_u_eq nan, -1e18 a step)
        (
            lambda tmp: {"task": "force", "target": 1e9},
            ValueError,
            r"target=1000000000.0: no pose presses the wall with F_d=1e\+09 N",
        ),
        (lambda tmp: {"task": "force", "target": 100.0}, ValueError, r"F_d=100 N"),
        # probe 4 row 3 (and 20): a calibration value no XM430 has
        (
            lambda tmp: {"calibration": _calibration_file(tmp, torque_constant=1e300)},
            CalibrationError,
            r"torque_constant=1e\+300 N m/A is not plausible for this robot: expected 0.1..10.0",
        ),
        (
            lambda tmp: {"calibration": _calibration_file(tmp, torque_constant=0.01)},
            CalibrationError,
            r"torque_constant=0.01 N m/A is not plausible",
        ),
        (
            lambda tmp: {"calibration": _calibration_file(tmp, friction_viscous=1e300)},
            CalibrationError,
            r"friction_viscous=1e\+300 N m s/rad is not plausible .* expected 0.0..0.2",
        ),
        (
            lambda tmp: {"calibration": _calibration_file(tmp, friction_coulomb=5.0)},
            CalibrationError,
            r"friction_coulomb=5.0 N m is not plausible",
        ),
        (
            lambda tmp: {"calibration": _calibration_file(tmp, friction_coulomb=-0.1)},
            CalibrationError,
            r"friction_coulomb=-0.1 N m is not plausible",
        ),
        # probe 4 row 20: friction the XM430 cannot have; compensated, it drove the link
        (
            lambda tmp: {"calibration": _calibration_file(tmp, friction_viscous=1.0)},
            CalibrationError,
            r"friction_viscous=1.0 N m s/rad is not plausible for this robot: expected 0.0..0.2",
        ),
        (
            lambda tmp: {"calibration": _calibration_file(tmp, friction_coulomb=1.0)},
            CalibrationError,
            r"friction_coulomb=1.0 N m is not plausible for this robot: expected 0.0..0.5",
        ),
        # probe 4 row 21: "raise current_limit" at the highest one, the offset at fault
        (
            lambda tmp: {"calibration": _calibration_file(tmp, torque_offset=1e300)},
            CalibrationError,
            r"torque_offset=1e\+300 N m is not plausible for this robot: expected -0.5..0.5 N m",
        ),
        (
            lambda tmp: {"calibration": _calibration_file(tmp, torque_offset=-0.6)},
            CalibrationError,
            r"torque_offset=-0.6 N m is not plausible",
        ),
        (
            lambda tmp: {"calibration": Calibration(torque_constant=0.1, torque_offset=0.5)},
            ValueError,
            r"current_limit=1193 \(3.209 A\) gives no torque .*torque_offset=0.5 N m: the offset is "
            r"larger .*; check torque_constant and torque_offset",
        ),
        (
            lambda tmp: {"calibration": Calibration(torque_offset=0.1), "current_limit": 10},
            ValueError,
            r"current_limit=10 \(0.027 A\) gives no torque .*; raise current_limit \(at most 1193\)",
        ),
        # probe 4 (low): a cutoff above the loop's Nyquist rate filters nothing
        (
            lambda tmp: {"velocity_cutoff_hz": 1e9, "encoder_velocity": "filter"},
            ValueError,
            r"velocity_cutoff_hz=1e\+09 is above the Nyquist rate of the control loop \(251.3 Hz, "
            r"half of control_hz=0, at most 503 Hz at 1000000 baud\).*<= 251.3, None \(20 Hz or that rate\)",
        ),
        (
            lambda tmp: {"velocity_cutoff_hz": 101, "control_hz": 200},
            ValueError,
            r"velocity_cutoff_hz=101 is above the Nyquist rate .*\(100 Hz, half of control_hz=200\)",
        ),
        # probe 4 row 4: an empty file was the datasheet defaults without the warning
        (
            lambda tmp: {"calibration": _calibration_file(tmp)},
            CalibrationError,
            r"calibration file .*calibration.toml holds no calibration keys; expected some of: ",
        ),
    ],
    ids=[
        "S11-log-empty",
        "S11-log-blank",
        "W2-motor-zero",
        "W2-encoder-zero",
        "U3-1e9-hz",
        "U3-600-hz",
        "M6-calibration-int",
        "M6-unknown-kwarg",
        "motor-curve-int",
        "baudrate",
        "S12-angle-limits-1e9",
        "S12-angle-limits-past-a-turn",
        "S12-angle-limits-bool",
        "S12-angle-limits-text",
        "S13-target-true",
        "S13-target-bool-array",
        "S13-force-target-true",
        "P4-1-force-target-1e9",
        "P4-1-force-target-100",
        "P4-3-torque-constant-1e300",
        "P4-3-torque-constant-tiny",
        "P4-3-friction-viscous-1e300",
        "P4-3-friction-coulomb-5",
        "P4-3-friction-coulomb-negative",
        "P4-20-friction-viscous-1",
        "P4-20-friction-coulomb-1",
        "P4-21-torque-offset-1e300",
        "P4-21-torque-offset-negative",
        "P4-21-offset-beyond-the-highest-current-limit",
        "P4-21-offset-beyond-a-low-current-limit",
        "P4-low-velocity-cutoff-1e9",
        "P4-low-velocity-cutoff-above-nyquist",
        "P4-4-empty-calibration",
    ],
)
def test_bad_env_arguments_are_refused_before_the_bus_and_any_file(
    emulator, tmp_path, kwargs, error, message
):
    logs = tmp_path / "logs"
    arguments = {"log": logs} | kwargs(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", WatchdogOffWarning)
        with pytest.raises(error, match=message) as caught:
            _env(emulator, tmp_path, **arguments)
    assert "\n" not in str(caught.value)
    assert emulator.packets == 0
    assert not logs.exists() and list(tmp_path.rglob("*.csv")) == []


def test_the_fastest_control_rate_the_bus_carries_is_accepted(emulator, tmp_path):
    from softrigid.hardware.bus import max_control_hz

    fastest = max_control_hz(1_000_000)
    assert 450 < fastest < 550  # 199 bytes of 10 bits at 1 Mbps
    _env(emulator, tmp_path, control_hz=int(fastest)).close()
    assert max_control_hz(4_000_000) == pytest.approx(4 * fastest)


def test_a_zero_offset_beyond_a_few_turns_is_refused_by_the_emulator_too(tmp_path):
    """W2: the emulator (and so `softrigid emulate --calibration`) loads the file the same way."""
    path = _calibration_file(tmp_path, motor_zero=99999999)
    with pytest.raises(CalibrationError, match="motor_zero=99999999 ticks is not a zero offset"):
        Emulator(calibration=path)
    with pytest.raises(CalibrationError, match="encoder_zero=20480 ticks"):
        Calibration(encoder_zero=20480)
    assert Calibration(motor_zero=-16384, encoder_zero=20479).motor_zero == -16384  # the ends


def test_homing_is_timed_by_the_wall_clock_when_paced(emulator, tmp_path, monkeypatch):
    """U3's other half: paced, the 0.3 s of stillness and the 10 s timeout are the wall clock's,
    so steps that overrun their period (here each one takes 10 periods) cannot stretch them."""
    import time

    env = _env(emulator, tmp_path, control_hz=500)
    waits = []

    def slow_wait() -> bool:
        time.sleep(10 / 500)  # every step overruns: 20 ms instead of 2 ms
        waits.append(1)
        return True

    monkeypatch.setattr(env.unwrapped, "_wait", slow_wait)
    env.reset(seed=0)
    env.close()
    # counted in periods, stillness would need 0.3 s * 500 Hz = 150 steps (3 s of 20 ms steps)
    assert len(waits) < 100


def test_a_baud_rate_nobody_answers_is_named_with_the_devices_other_rates(emulator, tmp_path):
    """M7: the rate asked for and the XM430's others, not "this env expects" (calibrate shares
    the bus's connection, so the same words)."""
    from softrigid.hardware.calibration_procedure import calibrate

    connects = [
        lambda: _env(emulator, tmp_path, baudrate=57600),
        lambda: calibrate(
            emulator.port, out=tmp_path / "c.toml", baudrate=57600, ask=input, say=print
        ),
    ]
    for connect in connects:
        with pytest.raises(HardwareConnectionError) as caught:
            connect()
        text = str(caught.value)
        assert "the baud rate asked for is 57600" in text
        assert "1000000" in text and "4500000" in text and "this env" not in text
    assert not (tmp_path / "c.toml").exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--motor-ids", "1,2"], r"--motor-ids 1,2 includes 2, the encoder board's id "),
        (["--motor-ids", "3,1", "--encoder-id", "3"], r"--motor-ids 3,1 includes 3"),
        (["--encoder-id", "1"], r"--motor-id and --encoder-id are both 1 \(defaults 1 and 2\)"),
        (["--motor-id", "2"], r"--motor-id and --encoder-id are both 2 \(defaults 1 and 2\)"),
    ],
    ids=["motor-ids-hold-the-board", "motor-ids-explicit", "encoder-id-1", "motor-id-2"],
)
def test_emulates_id_clash_names_both_options_and_their_defaults(argv, message):
    """M8: the clash with the default of the option not given is named."""
    from softrigid.experiments.checks import UsageError
    from softrigid.experiments.cli import build_parser
    from softrigid.experiments.commands import emulate

    args = build_parser().parse_args(["emulate", *argv])
    with pytest.raises(UsageError, match=message):
        emulate.make_emulator(args)


def test_the_emulators_id_clash_names_the_encoder_board():
    with pytest.raises(
        ValueError, match=r"encoder_id=2 is also a servo's id \(motor ids \[1, 2\]\)"
    ):
        Emulator(motor_ids=[1, 2])
    with pytest.raises(ValueError, match=r"encoder_id=1 is also a servo's id"):
        Emulator(encoder_id=1)


@pytest.mark.parametrize("command", ["calibrate", "emulate"])
def test_a_baud_rate_the_xm430_does_not_take_is_refused_by_its_option(command, tmp_path, capsys):
    """M9: calibrate checks --baudrate as emulate does, before any port is opened."""
    from softrigid.experiments.cli import main

    argv = [command, "--baudrate", "12345"]
    if command == "calibrate":
        argv += ["--port", "/dev/null", "--out", str(tmp_path / "c.toml")]
    with pytest.raises(SystemExit) as caught:
        main(argv)
    assert caught.value.code == 2
    err = capsys.readouterr().err
    assert "argument --baudrate: expected one of 9600, 57600, 115200, 1000000" in err
    assert "/dev/null" not in err and len(err.strip().splitlines()) == 1


def test_calibrate_with_stdin_closed_says_it_is_interactive(tmp_path, capsys, monkeypatch):
    """M10: the CLI with stdin at EOF: one line, exit 2, torque off, no file."""
    import io

    from softrigid.experiments.cli import main

    monkeypatch.setattr("sys.stdin", io.StringIO(""))
    out = tmp_path / "c.toml"
    with Emulator() as emu:
        rc = main(["calibrate", "--port", emu.port, "--out", str(out)])
        assert not emu.torque_enabled
    err = capsys.readouterr().err
    assert rc == 2
    assert "stdin was closed at the prompt: calibrate is interactive" in err
    assert "EOF when reading a line" not in err and not out.exists()


def test_the_angle_limits_of_a_whole_turn_and_a_numeric_target_are_taken():
    """The bounds themselves: limits at +-pi, a target of 1 (an int, not a bool)."""
    from softrigid.hardware.config import HardwareConfig

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # no calibration: datasheet defaults
        config = HardwareConfig(
            log=None, angle_limits=(-math.pi, math.pi), target=1, retries=0
        )  # retries=0: the tests' patient SDK waits past the default watchdog
    assert config.angle_limits == (-math.pi, math.pi) and config.target == 1.0


# ------------------------------------------------------------------ the emulator's options (probe 3)
@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--lockstep-dt", "1e-12"], r"argument --lockstep-dt: '1e-12' is out of range; "),
        (["--lockstep-dt", "1e9"], r"expected a finite number >= 1e-05 and <= 1"),
        (["--lockstep-dt", "0"], r"'0' is out of range; expected a finite number > 0"),
        (["--delay", "1e9"], r"--delay 1e\+09 s is not below the bus's reply timeout"),
        (["--delay", "{over}"], r"ms at 1000000 baud .*give --delay < "),
        (["--delay", "{over}", "--baudrate", "57600"], r"ms at 57600 baud"),
        (["--drop", "1000000000"], r"argument --drop: '1000000000' is out of range; .*<= 10000"),
        (["--drop", "0.5"], r"argument --drop: '0.5': expected an integer"),
    ],
    ids=[
        "S11-lockstep-dt-1e-12",
        "S11-lockstep-dt-1e9",
        "lockstep-dt-0",
        "S11-delay-1e9",
        "S11-delay-past-the-timeout",
        "S11-delay-past-the-timeout-57600",
        "S11-drop-1e9",
        "drop-a-fraction",
    ],
)
def test_emulates_fault_and_step_options_are_bounded_before_the_pty(argv, message, capsys):
    """S11: each option named, what is accepted said, one line, exit 2, no device opened.
    (``--drop`` counts replies, so ``--drop 2`` is two dropped replies, not a probability.)"""
    from softrigid.experiments.cli import main
    from softrigid.experiments.commands.emulate import reply_timeout_s

    # the SDK's timeout as this process has it (the tests' SDK is patient: 0.2 s, not 34 ms)
    over = f"{1.5 * reply_timeout_s(1_000_000):.4f}"
    argv = [a.replace("{over}", over) for a in argv]
    try:
        code = main(["emulate", *argv])  # a UsageError: 2
    except SystemExit as exit_:  # argparse's refusal of the option
        code = exit_.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "device ready" not in err
    assert re.search(message, err), err


@pytest.mark.parametrize(
    "argv",
    [["--drop", "2"], ["--delay", "0.01"], ["--lockstep-dt", "1e-5"], ["--lockstep-dt", "1"]],
    ids=["drop-2", "delay-10ms", "lockstep-dt-low", "lockstep-dt-high"],
)
def test_emulates_options_inside_the_bounds_make_an_emulator(argv):
    from softrigid.experiments.cli import build_parser
    from softrigid.experiments.commands import emulate

    args = build_parser().parse_args(["emulate", *argv])
    emu = emulate.make_emulator(args)
    assert emu.faults.drop == args.drop and emu.faults.delay == args.delay
    assert emu.lockstep_dt == args.lockstep_dt


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: Emulator(lockstep_dt=1e-12), r"lockstep_dt=1e-12 is out of range; expected s "),
        (lambda: Emulator(lockstep_dt=1e9), r"expected s from 1e-05 to 1"),
        (lambda: Emulator(lockstep_dt=True), r"lockstep_dt=True is not a number"),
        (lambda: Emulator(physics_dt=math.nan), r"physics_dt=nan is not finite"),
        (lambda: Emulator().set_delay(1e9), r"delay=1000000000.0 is out of range; .*<= 60"),
        (lambda: Emulator().set_delay(-1), r"delay=-1 is out of range"),
        (lambda: Emulator().delay_next(math.inf), r"delay=inf is not finite"),
        (lambda: Emulator().drop_next(-2), r"n=-2 is out of range; expected an integer >= 0"),
        (lambda: Emulator().drop_next(0.5), r"n=0.5 is not an integer"),
        (lambda: Emulator().corrupt_next(True), r"n=True is not an integer"),
    ],
    ids=[
        "S11-lockstep-dt-1e-12",
        "S11-lockstep-dt-1e9",
        "lockstep-dt-bool",
        "physics-dt-nan",
        "S11-set-delay-1e9",
        "set-delay-negative",
        "delay-next-inf",
        "drop-negative",
        "drop-fraction",
        "corrupt-bool",
    ],
)
def test_the_emulators_own_fault_and_step_arguments_are_checked(make, message):
    with pytest.raises(ValueError, match=message):
        make()


# ---------------------------------------------------------------------------- the fourth probe
@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"torque_constant": 1e300}, r"torque_constant=1e\+300 N m/A is not plausible"),
        ({"friction_viscous": 3.0}, r"friction_viscous=3.0 N m s/rad is not plausible"),
        ({}, r"holds no calibration keys"),
    ],
    ids=["P4-3-torque-constant", "P4-3-friction", "P4-4-empty"],
)
def test_p4_an_implausible_or_empty_calibration_is_refused_by_the_emulator_too(
    tmp_path, values, message
):
    """Probe 4 rows 3-4: `softrigid emulate --calibration` loads the file the same way."""
    with pytest.raises(CalibrationError, match=message):
        Emulator(calibration=_calibration_file(tmp_path, **values))


def test_p4_calibration_values_inside_the_ranges_load(tmp_path):
    """Probe 4 rows 3-4: the bounds' ends, one key alone, and the datasheet's values load."""
    path = _calibration_file(tmp_path, torque_constant=0.1, friction_viscous=0.2)
    assert Calibration.load(path) == Calibration(torque_constant=0.1, friction_viscous=0.2)
    assert Calibration.load(_calibration_file(tmp_path, torque_constant=10.0)).torque_constant == 10
    assert Calibration(friction_coulomb=0.5).friction_coulomb == 0.5
    assert Calibration(torque_offset=-0.5).torque_offset == -0.5


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.array([True]), r"action array\(\[ True\]\) has dtype bool; expected one finite torque"),
        ([False], r"has dtype bool"),
        (np.array(["0.5"]), r"has dtype <U3"),
    ],
    ids=["P4-2-bool-array", "P4-2-bool-list", "P4-2-string"],
)
def test_p4_a_bool_action_is_refused_with_torque_off(emulator, tmp_path, action, message):
    """Probe 4 row 2: True was taken as 1 N m; now refused as the sim envs refuse it."""
    env = _env(emulator, tmp_path)
    try:
        env.reset(seed=0)
        with pytest.raises(ValueError, match=message):
            env.step(action)
        assert env.unwrapped.fault is not None  # stopped with torque off, as for a NaN action
    finally:
        env.close()


def test_p4_a_force_target_no_pose_holds_is_refused_at_reset(emulator, tmp_path):
    """Probe 4 row 1: reset(options={"target": [1e9]}) is refused before anything moves; a valid
    force target still resets."""
    env = _env(emulator, tmp_path, task="force", target=0.5)
    try:
        obs, _ = env.reset(seed=0)
        assert obs[4] == 0.5
        with pytest.raises(ValueError, match=r"no pose presses the wall with F_d=1e\+09 N"):
            env.reset(options={"target": [1e9]})
        assert env.unwrapped.target == 0.5
        obs, _ = env.reset(options={"target": 1.0})
        assert obs[4] == 1.0
    finally:
        env.close()


def test_p4_a_reset_that_fails_with_the_friction_compensation_on_names_it(emulator, tmp_path):
    """Probe 4 row 20: a compensation larger than the emulator's joint friction (0.2 N m s/rad
    against its 0.02 damping) drives link 1 during the homing; the reset's error blamed the zero,
    the direction and the torque constant. Now it names the compensation and its terms; without
    the compensation the same calibration homes."""
    calibration = Calibration(friction_viscous=0.2)
    env = _env(emulator, tmp_path, calibration=calibration, compensate_friction=True, start=1.0)
    try:
        with pytest.raises(
            HardwareError,
            match=r"did not settle at 1.000 rad .*check the friction compensation first "
            r"\(compensate_friction=True adds friction_viscous=0.2 N m s/rad \* q1' \+ "
            r"friction_coulomb=0.0 N m \* sign\(q1'\).*try compensate_friction=False\)",
        ):
            env.reset(seed=0)
    finally:
        env.close()
    env = _env(emulator, tmp_path, calibration=calibration, start=1.0)
    try:
        env.reset(seed=0)
        assert abs(env.unwrapped._state[0] - 1.0) < 0.05
    finally:
        env.close()


@pytest.mark.parametrize("port", ["", "  "], ids=["P4-low-port-empty", "P4-low-port-blank"])
def test_p4_an_empty_port_name_is_called_out(tmp_path, port):
    """Probe 4 (low): port='' read "serial port  does not exist", the name an empty gap."""
    with pytest.raises(ValueError, match=rf"port={port!r} is an empty name; expected the serial"):
        gym.make(HW, port=port, calibration=Calibration(), log=tmp_path / "logs")
    assert not (tmp_path / "logs").exists()


def test_p4_the_default_velocity_cutoff_follows_a_slow_loop():
    """The default cutoff is 20 Hz, or the loop's Nyquist rate if lower (57600 baud carries at
    most 28.9 Hz unpaced, control_hz=10 is 10 Hz): a slow loop is not refused for a default."""
    from softrigid.hardware.config import HardwareConfig

    def cutoff(**kwargs):
        config = HardwareConfig(calibration=Calibration(), log=None, retries=0, **kwargs)
        return config.velocity_cutoff_hz

    assert cutoff(baudrate=57600, control_hz=0) == pytest.approx(28.94 / 2, abs=0.01)
    assert cutoff(control_hz=10) == 5
    assert cutoff() == 20
    assert cutoff(velocity_cutoff_hz=100) == 100


def test_the_hardware_and_the_sim_refuse_a_force_target_in_the_same_words():
    """One check (envs.episode.check_holding_force) serves both envs: the same reason and the
    same remedy after the argument's name."""
    from softrigid.hardware.config import HardwareConfig

    with pytest.raises(ValueError) as hardware:
        HardwareConfig(calibration=Calibration(), log=None, retries=0, task="force", target=1e9)
    sim = gym.make("softrigid/TestbedForce-v0")
    sim.reset(seed=0)
    with pytest.raises(ValueError) as simulated:
        sim.reset(options={"target": [1e9]})
    reason = str(hardware.value).removeprefix("target=1000000000.0: ")
    assert reason == str(simulated.value).removeprefix("options['target']=[1000000000.0]: ")
    assert reason.startswith("no pose presses the wall with F_d=1e+09 N")
    assert reason.endswith("; expected a force the coupling can press with")
