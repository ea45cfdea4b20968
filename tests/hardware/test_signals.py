"""SIGINT, SIGTERM and SIGHUP to a program driving the hardware env: torque off, the log intact.

A child process drives ``TestbedHardware-v0`` (bus watchdog off, so only the env can stop the
motor) against an emulator in this test process; the test signals it mid-run. Then, in this
process, that a host program's own handlers are chained to, an ignored signal stays ignored, and
nothing is installed from another thread.
"""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest
import softrigid.envs  # noqa: F401
from hardware_envs import open_env
from softrigid.hardware import Emulator, safety
from softrigid.hardware.trial_log import load_trials

CHILD = textwrap.dedent(
    """
    import sys
    import warnings

    import gymnasium as gym
    import numpy as np
    import softrigid.envs  # noqa: F401
    from softrigid.hardware import Calibration

    warnings.simplefilter("ignore")
    env = gym.make(
        "softrigid/TestbedHardware-v0", port=sys.argv[1], calibration=Calibration(),
        control_hz=200, log=sys.argv[2], watchdog_ms=0, max_episode_steps=None,
    )
    env.reset(seed=0)
    n = 0
    while True:
        env.step(np.array([-0.05]))
        n += 1
        if n == 20:
            print("running", flush=True)
    """
)


def _start(emu: Emulator, log) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", CHILD, emu.port, str(log)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.mark.parametrize("name", ["SIGINT", "SIGTERM", "SIGHUP"])
def test_a_signal_to_a_driving_program_turns_torque_off_and_keeps_the_log(tmp_path, name):
    with Emulator() as emu:
        child = _start(emu, tmp_path / "run.csv")
        guard = threading.Timer(60, child.kill)  # never hang the test run on a stuck child
        guard.start()
        try:
            for line in child.stdout:  # (it prints the log's path first)
                if line.strip() == "running":
                    break
            assert child.poll() is None, child.stderr.read()
            assert emu.torque_enabled and emu.motor.get("goal_current") != 0
            child.send_signal(getattr(signal, name))
            child.wait(timeout=20)
        finally:
            guard.cancel()
            if child.poll() is None:
                child.kill()
                child.wait()
        # torque off (the watchdog is off: only the env's handler can have done it), and the
        # servo stays off: nothing drives it any more
        assert not emu.torque_enabled
        time.sleep(0.05)
        assert not emu.torque_enabled and emu.motor.current == 0
        # the process ended as the signal says (SIGINT: KeyboardInterrupt)
        assert child.returncode == -getattr(signal, name) or (
            name == "SIGINT" and child.returncode in (1, 130)
        ), child.stderr.read()
        # the log parses, every row a whole step, numbered from 1
        data = load_trials(tmp_path / "run.csv")
        with open(tmp_path / "run.csv") as f:
            steps = [int(r["step"]) for r in csv.DictReader(f)]
        assert len(data) == len(steps) >= 20 and steps == list(range(1, len(steps) + 1))


def _env(emu, tmp_path):
    return open_env(emu, log=tmp_path)


def test_a_host_programs_handler_is_chained_to_and_restored(tmp_path):
    calls = []

    def host_handler(signum, frame):
        calls.append(signum)

    previous = signal.signal(signal.SIGTERM, host_handler)
    try:
        with Emulator() as emu:
            env = _env(emu, tmp_path)
            env.reset(seed=0)
            env.step(np.array([0.02]))
            assert signal.SIGTERM in safety.installed() and emu.torque_enabled
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.01)  # the handler runs between bytecodes of this (main) thread
            assert calls == [signal.SIGTERM]  # the host's handler ran, after ours
            assert not emu.torque_enabled and env.unwrapped.bus is None  # the env closed
            assert len(load_trials(env.unwrapped.log_path)) == 1
            # with no env open, the host's handler is back where it was
            assert signal.getsignal(signal.SIGTERM) is host_handler
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_an_ignored_signal_stays_ignored_and_threads_install_nothing(tmp_path):
    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        with Emulator() as emu:
            env = _env(emu, tmp_path)
            assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN  # nohup: not ours to change
            assert signal.SIGTERM in safety.installed()
            env.close()
            assert not safety.installed()
            made = []
            thread = threading.Thread(target=lambda: made.append(_env(emu, tmp_path)))
            thread.start()
            thread.join()
            assert not safety.installed()  # only the main thread can install handlers
            made[0].close()
    finally:
        signal.signal(signal.SIGHUP, previous)
