"""The emulator on the testbed twin with its unmodeled effects (``Emulator(effects=...)``,
``softrigid emulate --effects``): the same effects ``Testbed-v0`` takes, seen through the bus with
the real dynamixel-sdk: the XM430's torque-current curve, break-away friction, one control period of
latency in the Present values, and the command line's option.
"""

from __future__ import annotations

import argparse

import numpy as np
import pytest
from softrigid.envs.effects import load_effects, motor_torque
from softrigid.experiments.commands import emulate
from softrigid.hardware import Calibration, Emulator, TestbedBus
from softrigid.hardware.control_table import CURRENT_UNIT_A, TICKS_PER_REV

TICK = 2 * np.pi / TICKS_PER_REV


def _drive(emu: Emulator, units: int, cycles: int) -> tuple[list, list]:
    """``cycles`` control cycles at Goal Current ``units``: the angles the bus read (rad) and the
    emulator's true ones after each."""
    calibration = Calibration()
    bus = TestbedBus(emu.port, watchdog_ms=0)
    try:
        bus.enable_torque()
        seen, true = [], []
        for _ in range(cycles):
            bus.write_goal_current(units)
            status = bus.read()
            seen.append(calibration.motor_angle(status.motor["present_position"]))
            true.append(emu.q[0])
    finally:
        bus.close()
    return seen, true


def test_the_emulator_takes_the_twins_effects():
    with Emulator(effects="testbed") as emu:
        assert emu.effects == load_effects("testbed")
        assert emu.model.effects is not None and emu.X.shape == (1, emu.model.state_dim)
        assert emu.model.state_dim > 4
        emu.set_state((0.2, -0.1))
        assert emu.q.tolist() == [0.2, -0.1]
    with Emulator() as ideal:
        assert ideal.effects is None and ideal.X.shape == (1, 4)


def test_the_motor_follows_the_xm430_curve_not_the_calibration():
    units = 200  # 0.538 A: 0.729 N m on the curve, 0.958 N m by the linear calibration
    with Emulator(effects={"motor": None}) as emu:
        bus = TestbedBus(emu.port, watchdog_ms=0)
        bus.enable_torque()
        bus.write_goal_current(units)
        bus.read()
        applied = emu.motor_torque()
        bus.close()
    fx = load_effects({"motor": None})
    assert applied == pytest.approx(float(motor_torque(units * CURRENT_UNIT_A, fx.motor)))
    assert applied == pytest.approx((units * CURRENT_UNIT_A - 0.13) / 0.56)
    assert abs(applied - Calibration().torque(units)) > 0.2


@pytest.mark.parametrize(
    ("effects", "units"),
    [
        ({"motor": None}, 40),  # 0.108 A: below the curve's 0.13 A, no torque at all
        ({"friction": None}, 3),  # 0.0144 N m: below the 0.015 N m break-away torque
    ],
    ids=["motor-offset", "stiction"],
)
def test_a_torque_below_break_away_leaves_the_link_still(effects, units):
    with Emulator(effects=effects) as emu:
        _, true = _drive(emu, units, 60)
    assert max(abs(q) for q in true) < 1e-9
    with Emulator() as ideal:
        _, moved = _drive(ideal, units, 60)
    assert max(abs(q) for q in moved) > 10 * TICK  # the ideal plant moves under the same current


def test_latency_reports_the_state_one_control_period_old():
    with Emulator(effects={"latency": None}) as emu:
        seen, true = _drive(emu, 120, 40)
    steps = np.abs(np.diff(true))
    assert steps[5:].min() > 3 * TICK  # moving: a period's lag is visible
    lagged = np.abs(np.array(seen[1:]) - np.array(true[:-1]))
    assert lagged.max() <= TICK  # the previous cycle's angle, on the tick grid
    assert np.abs(np.array(seen[6:]) - np.array(true[6:])).min() > 2 * TICK
    with Emulator() as ideal:
        seen, true = _drive(ideal, 120, 40)
    assert np.abs(np.array(seen) - np.array(true)).max() <= TICK  # no effects: no lag


def _parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    emulate.add_arguments(parser)
    return parser.parse_args(list(argv))


@pytest.mark.parametrize(
    ("argv", "names"),
    [
        ((), None),
        (("--effects", "none"), None),
        (("--effects", "testbed"), load_effects("testbed").names),
        (("--effects", "motor,friction"), ("motor", "friction")),
        (("--effects", "latency"), ("latency",)),
    ],
    ids=["default", "none", "testbed", "two", "one"],
)
def test_the_emulate_command_takes_effects(argv, names):
    emu = emulate.make_emulator(_parse(*argv))
    assert (None if emu.effects is None else emu.effects.names) == names


@pytest.mark.parametrize(
    ("value", "message"),
    [("testbd", "is not a preset"), ("motor,frction", "unknown effect")],
)
def test_the_emulate_command_refuses_unknown_effects(value, message, capsys):
    with pytest.raises(SystemExit) as caught:
        _parse("--effects", value)
    assert caught.value.code == 2 and message in capsys.readouterr().err


def _creep(effects) -> tuple[float, float]:
    """Link 1's angle (rad, as the bus reads it) 0.75 s and 3 s after a step of the Goal Current
    to 30 units (0.14 N m), link 2 held: by 0.75 s the elastic plant has settled; a viscoelastic
    coupling keeps giving way over its relaxation time (0.5 s)."""
    with Emulator(effects=effects) as emu:
        emu.hold(True)
        seen, _ = _drive(emu, 30, 600)  # 5 ms a cycle
    return seen[149], seen[-1]


def test_the_viscoelastic_silicone_creeps_under_a_held_torque_through_the_bus():
    early, late = _creep({"viscoelastic": None})
    assert late - early > 10 * TICK  # the Maxwell branch relaxes: the link gives way
    early, late = _creep(None)
    assert abs(late - early) <= 2 * TICK  # the elastic law alone holds its deflection
