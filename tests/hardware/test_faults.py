"""Cross-cutting: nothing lost, nothing silently wrong, torque always off: the hardware env against every fault.

Each fault the emulator injects (dropped, delayed, corrupted and short status packets, hardware
error bits, a watchdog trip, magnet loss, a silent device), with and without recovery. After each:
torque is off, confirmed by a fresh read from a second SDK connection (a reply whose ID,
instruction and length match the request) and by the emulator's state; the trial log parses with
the project's reader and has exactly the rows of the completed steps; no file was overwritten.
Then the regressions of the issue: log names in the same second, the 40 ms reply delay, a NaN
action, two openers of one port, arguments checked before the first byte, ``check_env``.
"""

from __future__ import annotations

import csv
import math
import os
import pathlib
import subprocess
import sys
import textwrap
import time
import warnings

import numpy as np
import pytest
import softrigid.envs  # noqa: F401
from dynamixel_sdk import PacketHandler, PortHandler
from hardware_envs import open_env
from softrigid.hardware import (
    Emulator,
    HardwareConnectionError,
    HardwareError,
    TestbedBus,
    TrialLog,
)
from softrigid.hardware.bus import TorqueNotConfirmedWarning
from softrigid.hardware.control_table import HW_OVERLOAD
from softrigid.hardware.trial_log import load_trials

NOT_CONFIRMED = "TORQUE OFF NOT CONFIRMED"


def _env(emu, log, **kwargs):
    return open_env(emu, log=log, **kwargs)


def _fresh_torque_enable(emu: Emulator, dxl_id: int = 1) -> int:
    """Torque Enable of ``dxl_id`` read over a second SDK connection; only a reply with the right
    ID, instruction (status) and length (3 data bytes, a length no one else asks for) counts."""
    port = PortHandler(emu.port)
    assert port.openPort() and port.setBaudRate(1_000_000)
    ph = PacketHandler(2.0)
    try:
        for _ in range(5):
            port.clearPort()
            ph.readTx(port, dxl_id, 64, 3)
            end = time.monotonic() + 0.3
            while time.monotonic() < end:
                port.setPacketTimeoutMillis((end - time.monotonic()) * 1000)
                rx, result = ph.rxPacket(port, False)
                if result == 0 and rx[4] == dxl_id and rx[7] == 0x55 and rx[5] | rx[6] << 8 == 7:
                    return rx[9]
                if result == -3001:
                    break
    finally:
        port.closePort()
    raise AssertionError(f"no fresh status from ID {dxl_id}")


def _snapshot(folder: pathlib.Path) -> dict[str, tuple[int, bytes]]:
    return {p.name: (p.stat().st_ino, p.read_bytes()) for p in sorted(folder.glob("*.csv"))}


def _assert_nothing_overwritten(before: dict, folder: pathlib.Path) -> None:
    after = _snapshot(folder)
    for name, (inode, content) in before.items():
        assert name in after, f"{name} disappeared"
        assert after[name][0] == inode, f"{name} was replaced"
        assert after[name][1].startswith(content), f"{name} was rewritten"


def _rows(path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


def _assert_log(path, steps: int) -> None:
    """The trial log parses and has exactly ``steps`` rows, numbered 1..steps."""
    data = load_trials(path)
    assert len(data) == steps
    assert [int(r["step"]) for r in _rows(path)] == list(range(1, steps + 1))


def _assert_torque_off(emu: Emulator) -> None:
    assert not emu.torque_enabled  # the emulator's state
    assert _fresh_torque_enable(emu) == 0  # and what the device says now


def _run(env, n: int) -> int:
    for _ in range(n):
        env.step(np.array([0.02]))
    return n


def _started(emu, tmp_path, n: int, **kwargs):
    """A hardware env on ``emu`` logging into ``tmp_path``, reset (seed 0) and run ``n`` steps:
    ``(env, n)``."""
    env = _env(emu, tmp_path, **kwargs)
    env.reset(seed=0)
    return env, _run(env, n)


# ---------------------------------------------------------------------------- retriable faults
RETRIABLE = {
    "dropped": ("drop_next", "drop"),
    "corrupted": ("corrupt_next", "corrupt"),
    "short": ("short_next", "short"),
}


@pytest.mark.parametrize("fault", list(RETRIABLE))
def test_retriable_fault_with_recovery(emulator, tmp_path, fault):
    env, done = _started(emulator, tmp_path, 10)
    getattr(emulator, RETRIABLE[fault][0])(1)
    _, _, _, _, info = env.step(np.array([0.02]))
    assert info["retries"] == 1
    q = emulator.q
    assert abs(env.unwrapped._state[0] - q[0]) < 2e-3  # the observation is the fresh one
    done += 1 + _run(env, 5)
    before = _snapshot(tmp_path)
    env.close()
    _assert_torque_off(emulator)
    (log,) = tmp_path.glob("*.csv")
    _assert_log(log, done)
    _assert_nothing_overwritten(before, tmp_path)


@pytest.mark.parametrize("fault", list(RETRIABLE))
def test_retriable_fault_without_recovery_says_loudly_torque_is_unconfirmed(
    emulator, tmp_path, fault
):
    env, done = _started(emulator, tmp_path, 10)
    before = _snapshot(tmp_path)
    getattr(emulator, RETRIABLE[fault][0])(10**6)  # every status packet from now on
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        with pytest.raises(HardwareError, match="no valid status") as caught:
            env.step(np.array([0.02]))
    loud = [w for w in seen if issubclass(w.category, TorqueNotConfirmedWarning)]
    confirmed = env.unwrapped.bus.torque_off_confirmed
    if fault == "short":
        # cut-short replies still carry Torque Enable first: a half reply to a later read has
        # the length of an earlier one of the same torque-off sequence, a fresh status
        assert confirmed is (NOT_CONFIRMED not in str(caught.value))
    else:
        # no reply can be trusted: the exception says so, instead of claiming it off
        assert confirmed is False and NOT_CONFIRMED in str(caught.value)
    assert not loud  # said once, in the exception's message: no warning repeats it
    assert not emulator.torque_enabled  # the writes themselves did arrive
    setattr(emulator.faults, RETRIABLE[fault][1], 0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", TorqueNotConfirmedWarning)
        env.close()  # now confirmed
    _assert_torque_off(emulator)
    (log,) = tmp_path.glob("*.csv")
    _assert_log(log, done)
    _assert_nothing_overwritten(before, tmp_path)


def test_delay_below_the_timeout_is_absorbed(emulator, tmp_path):
    env, done = _started(emulator, tmp_path, 5)
    emulator.set_delay(0.01)
    for _ in range(5):
        assert env.step(np.array([0.02]))[4]["retries"] == 0
    emulator.set_delay(0.0)
    done += 5 + _run(env, 5)
    env.close()
    _assert_torque_off(emulator)
    _assert_log(next(tmp_path.glob("*.csv")), done)


def test_a_40ms_reply_delay_raises_only_with_torque_confirmed_off(emulator, tmp_path, monkeypatch):
    """The issue's case: the SDK's own timeout (LATENCY_TIMER 16 ms: 34 ms), replies 40 ms late.
    Before, disable_torque() took a stale delayed status for its reply and the HardwareError came
    with torque still on."""
    import dynamixel_sdk.port_handler as sdk_port

    monkeypatch.setattr(sdk_port, "LATENCY_TIMER", 16)
    env, done = _started(emulator, tmp_path, 10, watchdog_ms=0)
    before = _snapshot(tmp_path)
    emulator.set_delay(0.04)
    with warnings.catch_warnings():
        warnings.simplefilter("error", TorqueNotConfirmedWarning)
        with pytest.raises(HardwareError, match="no valid status") as caught:
            env.step(np.array([0.02]))
    assert NOT_CONFIRMED not in str(caught.value)
    assert not emulator.torque_enabled  # off when the exception is raised, not some time later
    assert env.unwrapped.bus.torque_off_confirmed is True
    emulator.set_delay(0.0)
    env.close()
    _assert_torque_off(emulator)
    _assert_log(next(tmp_path.glob("*.csv")), done)
    _assert_nothing_overwritten(before, tmp_path)


# ---------------------------------------------------------------------------- faults that stop the run
STOPPING = {
    "overload": (
        lambda e: e.set_hardware_error(HW_OVERLOAD),
        "hardware error: overload",
        lambda e, env: env.unwrapped.reboot_motor(),
    ),
    "watchdog": (lambda e: e.trip_watchdog(), "bus watchdog tripped", lambda e, env: None),
    "magnet": (lambda e: e.lose_magnet(), "magnet missing", lambda e, env: e.lose_magnet(0)),
    "silent-encoder": (
        lambda e: e.silence(2),
        "no valid status from the bus after 4 tries",
        lambda e, env: e.silence(2, False),
    ),
    "delayed": (
        lambda e: e.set_delay(0.3),  # beyond the (patient, 202 ms) timeout
        "no valid status",
        lambda e, env: e.set_delay(0.0),
    ),
}


@pytest.mark.parametrize("recover", [False, True], ids=["no-recovery", "recovery"])
@pytest.mark.parametrize("fault", list(STOPPING))
def test_stopping_fault(emulator, tmp_path, fault, recover):
    inject, message, fix = STOPPING[fault]
    env, done = _started(emulator, tmp_path, 10)
    before = _snapshot(tmp_path)
    inject(emulator)
    with warnings.catch_warnings():
        warnings.simplefilter("error", TorqueNotConfirmedWarning)
        with pytest.raises(HardwareError, match=message) as caught:
            env.step(np.array([0.02]))
    assert NOT_CONFIRMED not in str(caught.value)
    assert not emulator.torque_enabled  # off at once: the servo answered the torque-off writes
    with pytest.raises(HardwareError, match="stopped after a fault"):
        env.step(np.array([0.0]))
    first = next(tmp_path.glob("*.csv"))
    _assert_log(first, done)
    if recover:
        fix(emulator, env)
        env.reset(seed=1)  # a new trial, in a new log file: the first one is kept as it was
        again = _run(env, 7)
        logs = sorted(tmp_path.glob("*.csv"), key=lambda p: p.stat().st_mtime_ns)
        assert len(logs) == 2 and logs[0] == first
        _assert_log(logs[1], again)
        assert {int(r["trial"]) for r in _rows(logs[1])} == {1}
    else:
        fix(emulator, env)
    env.close()
    _assert_torque_off(emulator)
    _assert_log(first, done)
    _assert_nothing_overwritten(before, tmp_path)


def test_silent_servo_cannot_confirm_and_says_so(emulator, tmp_path):
    env, done = _started(emulator, tmp_path, 5)
    emulator.silence(1)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        with pytest.raises(HardwareError) as caught:
            env.step(np.array([0.02]))
    assert str(caught.value).count(NOT_CONFIRMED) == 1 and "cut its power" in str(caught.value)
    assert not [w for w in seen if issubclass(w.category, TorqueNotConfirmedWarning)]  # once
    emulator.silence(1, False)
    env.close()
    _assert_torque_off(emulator)
    _assert_log(next(tmp_path.glob("*.csv")), done)


# ---------------------------------------------------------------------------- the regressions
def test_logs_opened_in_the_same_second_get_plain_suffixes(emulator, tmp_path, monkeypatch):
    import softrigid.hardware.env as hw_env

    monkeypatch.setattr(hw_env.time, "strftime", lambda fmt: "20260101-120000")
    names = []
    for _ in range(4):  # four runs in "the same second"
        env = _env(emulator, tmp_path)
        env.reset(seed=0)
        _run(env, 2)
        names.append(env.unwrapped.log_path.name)
        env.close()
    assert names == [
        "trial-20260101-120000.csv",
        "trial-20260101-120000-1.csv",
        "trial-20260101-120000-2.csv",
        "trial-20260101-120000-3.csv",
    ]
    # a .csv path: the same suffixes, and an existing file is never overwritten
    target = tmp_path / "run.csv"
    target.write_text("not mine\n")
    env = _env(emulator, target)
    env.reset(seed=0)
    assert env.unwrapped.log_path.name == "run-1.csv"
    env.close()
    assert target.read_text() == "not mine\n"
    # two writers racing for one name: the second is refused, not given the first one's file
    with TrialLog(tmp_path / "race.csv", exclusive=True):
        with pytest.raises(FileExistsError):
            TrialLog(tmp_path / "race.csv", exclusive=True)


def test_a_nan_action_turns_torque_off(emulator, tmp_path):
    env, done = _started(emulator, tmp_path, 5)
    assert emulator.torque_enabled
    for bad in (np.array([np.nan]), np.array([np.inf]), np.array([0.1, 0.2]), "up"):
        with pytest.raises(ValueError, match="torque is off"):
            env.step(bad)
        assert not emulator.torque_enabled
        with pytest.raises(HardwareError, match="stopped after a fault"):
            env.step(np.array([0.0]))
        _assert_log(env.unwrapped.log_path, done)
        env.reset(seed=0)  # back to work, in a new log
        done = _run(env, 3)
    env.close()
    _assert_torque_off(emulator)


def test_two_openers_of_one_port_get_a_clear_error(emulator, tmp_path):
    first = _env(emulator, tmp_path)
    first.reset(seed=0)
    sent = emulator.packets
    # a second env of this process is made (check_env's close check does that) but does not
    # open the port: it touches nothing, and cannot drive the motor while the first is open
    with pytest.warns(UserWarning, match="open the port at reset"):
        second = _env(emulator, tmp_path)
    assert emulator.packets == sent
    mine = rf"in use by this process \(PID {os.getpid()}"
    with pytest.raises(HardwareConnectionError, match=mine):
        second.reset(seed=0)
    with pytest.raises(HardwareConnectionError, match="in use"):
        TestbedBus(emulator.port)
    first.step(np.array([0.01]))  # the first one drives on
    first.close()
    second.reset(seed=0)  # free again once closed: the second one opens it now
    assert emulator.torque_enabled
    second.unwrapped.step(np.array([0.01]))  # (gymnasium's checker wrapper saw a reset fail)
    second.close()
    # another process holding it: the error names its PID
    child = subprocess.Popen(
        [
            sys.executable,
            "-c",
            textwrap.dedent(
                f"""
                import time
                from softrigid.hardware import TestbedBus
                bus = TestbedBus({emulator.port!r}, watchdog_ms=0)
                print("holding", flush=True)
                time.sleep(30)
                """
            ),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert child.stdout.readline().strip() == "holding"
        with pytest.raises(HardwareConnectionError, match=rf"in use by PID {child.pid} "):
            _env(emulator, tmp_path)
        assert emulator.packets > 0
    finally:
        child.kill()
        child.wait()
    _env(emulator, tmp_path).close()  # the lock died with it (a stale lock file blocks no one)


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"target": math.nan}, ValueError, "target=nan: expected one finite number"),
        ({"target": 3.0}, ValueError, "outside angle_limits"),
        ({"target": [0.1, 0.2]}, ValueError, "expected one finite number"),
        ({"start": 3.0}, ValueError, "start=3.0"),
        ({"motor_id": "1"}, ValueError, "motor_id='1'"),
        ({"motor_id": 2}, ValueError, "each device needs its own id"),
        ({"retries": -1}, ValueError, "retries=-1"),
        ({"current_limit": 5000}, ValueError, "current_limit=5000"),
        ({"velocity_cutoff_hz": 0.0}, ValueError, "velocity_cutoff_hz"),
        ({"control_hz": math.inf}, ValueError, "control_hz"),
        ({"angle_limits": (0.0, math.nan)}, ValueError, "angle_limits"),
        ({"compensate_friction": "yes"}, TypeError, "compensate_friction"),
        ({"watchdog_ms": True}, ValueError, "watchdog_ms"),
        ({"log": "/proc/softrigid-logs"}, ValueError, "cannot write in /proc"),
        ({"log": 5}, TypeError, "log=5"),
    ],
)
def test_every_argument_is_checked_before_the_first_byte(
    emulator, tmp_path, kwargs, error, message
):
    with pytest.raises(error, match=message):
        _env(emulator, kwargs.pop("log", tmp_path), **kwargs)
    assert emulator.packets == 0  # not one byte went on the bus
    assert not emulator.torque_enabled


def test_a_log_under_a_file_is_refused_before_the_bus(emulator, tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match="is a file, not a folder"):
        _env(emulator, tmp_path / "file" / "logs")
    assert emulator.packets == 0


def test_bad_reset_options_move_nothing(emulator, tmp_path):
    env = _env(emulator, tmp_path)
    sent = emulator.packets
    for options in ({"target": math.nan}, {"start": 9.0}, {"speed": 1}):
        with pytest.raises(ValueError):
            env.reset(seed=0, options=options)
    assert emulator.packets == sent and not emulator.torque_enabled
    env.reset(seed=0, options={"target": 0.3})
    assert env.unwrapped.target == 0.3
    env.close()


def test_check_env_passes_against_the_emulator(emulator, tmp_path):
    from gymnasium.utils.env_checker import check_env

    env = _env(emulator, tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # Box bounds advice, not errors
        check_env(env.unwrapped, skip_render_check=True)
    env.close()
    _assert_torque_off(emulator)
