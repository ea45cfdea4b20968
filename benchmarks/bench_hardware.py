"""The hardware path's speed: raw dynamixel-sdk round trips against the env's step rate.

    python benchmarks/bench_hardware.py [--steps N]

The emulator (``python -m softrigid.hardware.emulator``, the code of ``softrigid emulate``,
lock-step) runs in a separate process. Prints:
- raw SDK: sync write of the goal current + sync read of addresses 64-135 of both devices (what
  the env reads each step), round trips per second;
- env: ``TestbedHardware-v0`` steps per second with the control period set to 0, and its ratio to
  the raw rate. Target: >= 0.8 (the env's own overhead small beside the bus);
- missed deadlines at 200 Hz and 500 Hz (fraction of steps that overran the period).
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import time
import warnings

import numpy as np


def start_emulator(*extra: str) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "softrigid.hardware.emulator", *extra],
        stdout=subprocess.PIPE,
        text=True,
    )
    line = proc.stdout.readline()
    if not line.startswith("device ready at "):
        proc.kill()
        raise RuntimeError(f"the emulator did not start: {line!r}")
    return proc, line.split()[-1]


def raw_rate(port_path: str, steps: int) -> float:
    from dynamixel_sdk import GroupSyncRead, GroupSyncWrite, PacketHandler, PortHandler
    from softrigid.hardware.bus import READ_LENGTH, READ_START
    from softrigid.hardware.control_table import XM430, encode

    torque, mode, goal = XM430["torque_enable"], XM430["operating_mode"], XM430["goal_current"]
    port = PortHandler(port_path)
    port.openPort()
    port.setBaudRate(1_000_000)
    ph = PacketHandler(2.0)
    # what the env does before its loop: Return Delay Time 0 (the default 250 = 500 us is added
    # to every reply, by the emulator too), current control, Goal Current 0, torque on
    ph.write1ByteTxRx(port, 1, torque.address, 0)
    for dxl_id in (1, 2):
        ph.write1ByteTxRx(port, dxl_id, XM430["return_delay_time"].address, 0)
    ph.write1ByteTxRx(port, 1, mode.address, 0)
    ph.write2ByteTxRx(port, 1, goal.address, 0)
    ph.write1ByteTxRx(port, 1, torque.address, 1)
    writer = GroupSyncWrite(port, ph, goal.address, goal.size)
    writer.addParam(1, list(encode(goal, 0)))
    reader = GroupSyncRead(port, ph, READ_START, READ_LENGTH)
    reader.addParam(1)
    reader.addParam(2)
    for _ in range(50):
        writer.txPacket()
        reader.txRxPacket()
    five = list(encode(goal, 5))
    start = time.perf_counter()
    for _ in range(steps):
        writer.changeParam(1, five)
        writer.txPacket()
        if reader.txRxPacket() != 0:
            raise RuntimeError("a raw round trip failed")
    rate = steps / (time.perf_counter() - start)
    ph.write1ByteTxRx(port, 1, torque.address, 0)
    port.closePort()
    return rate


def env_rate(port_path: str, steps: int, control_hz: float = 0.0) -> tuple[float, float]:
    import gymnasium as gym
    import softrigid.envs  # noqa: F401
    from softrigid.hardware import Calibration

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make(
            "softrigid/TestbedHardware-v0",
            port=port_path,
            calibration=Calibration(),
            control_hz=control_hz,
            log=None,
            max_episode_steps=None,
            watchdog_ms=1000,  # longer than a try's wait with the patient SDK of main()
        )
    env.reset(seed=0)
    action = np.array([0.01])
    start = time.perf_counter()
    for _ in range(steps):
        _, _, _, _, info = env.step(action)
    rate = steps / (time.perf_counter() - start)
    overruns = info["overruns"] / steps
    env.close()
    return rate, overruns


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, default=3000)
    args = parser.parse_args()
    import dynamixel_sdk.port_handler as sdk_port

    # A reply timeout of 102 ms instead of 34: on a loaded machine the emulator's process can be
    # kept off the CPU longer than 34 ms, and one missed reply would end the raw loop. The timeout
    # costs nothing while replies come, so the rates and their ratio are unchanged by it.
    sdk_port.LATENCY_TIMER = 50
    proc, port = start_emulator()
    try:
        raw = raw_rate(port, args.steps)
        env, _ = env_rate(port, args.steps)
        print(f"raw SDK      sync write + sync read (2 ids, 72 bytes) {raw:8.0f} round trips/s")
        print(
            f"env          TestbedHardware-v0 step, period 0      {env:8.0f} steps/s   ratio {env / raw:5.2f}  (target >= 0.8)"
        )
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=10)
    proc, port = start_emulator("--mode", "realtime")
    try:
        for hz in (200, 500):
            _, missed = env_rate(port, int(hz * 2), control_hz=hz)
            print(
                f"deadlines    {hz} Hz for 2 s: {100 * missed:5.1f} % of steps overran the period"
            )
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=10)


if __name__ == "__main__":
    main()
