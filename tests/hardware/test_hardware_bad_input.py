"""The hardware layer against bad input and broken links, one table a class of defect: the torque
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
import warnings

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
from softrigid.hardware.control_table import CURRENT_UNIT_A

HW = "softrigid/TestbedHardware-v0"


def _env(emu, tmp_path, **kwargs):
    return open_env(emu, **({"log": tmp_path / "log.csv"} | kwargs))


# ---------------------------------------------------------------------------- the applied torque
def test_the_log_and_info_hold_the_applied_torque_in_a_clamped_run(emulator, tmp_path):
    """current_limit=200 gives at most 200 * 2.69 mA * 1.78 N m/A = 0.958 N m: the action space
    and the torque limit become that, and every logged and reported torque is what the emulator
    applies (the Goal Current written, through the calibration), not the action."""
    env = _env(emulator, tmp_path, current_limit=200)
    capacity = 1.78 * 200 * CURRENT_UNIT_A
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
    ],
    ids=["beyond-current-limit", "1e6", "offset-eats-capacity", "no-current"],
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


def test_the_env_reports_a_dead_port_with_torque_off_attempted(tmp_path):
    emu = Emulator()
    emu.start()
    env = _env(emu, tmp_path)
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.array([0.05]))
    emu.stop()
    with pytest.warns(TorqueNotConfirmedWarning):
        with pytest.raises(HardwareError, match="stopped working") as caught:
            env.step(np.array([0.05]))
    assert isinstance(caught.value, PortLostError)  # not pyserial's or termios' own error
    assert "TORQUE OFF NOT CONFIRMED" in str(caught.value)
    with pytest.warns(TorqueNotConfirmedWarning):
        env.close()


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
