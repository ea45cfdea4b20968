"""The hardware path for real: the official dynamixel-sdk against the emulator over a pty.

No mock of the SDK anywhere: the env and the tests talk Protocol 2.0 bytes through a Linux pty to
``softrigid.hardware.Emulator``.
"""

from __future__ import annotations

import csv
import time
import warnings

import gymnasium as gym
import numpy as np
import pytest
import softrigid.envs  # noqa: F401
from dynamixel_sdk import COMM_SUCCESS, GroupSyncRead, PacketHandler, PortHandler
from hardware_envs import connect, open_env
from softrigid.controllers import CollocatedPD
from softrigid.envs.step_contract import REWARD_WEIGHTS, reward_terms
from softrigid.hardware import (
    Calibration,
    CalibrationError,
    Emulator,
    HardwareConnectionError,
    HardwareError,
    TestbedBus,
)
from softrigid.hardware import protocol as P
from softrigid.hardware.bus import READ_LENGTH, READ_START
from softrigid.hardware.control_table import (
    CURRENT_UNIT_A,
    ENCODER,
    HW_OVERLOAD,
    MAGNET_WEAK,
    TICKS_PER_REV,
    VELOCITY_UNIT_RAD_S,
    XM430,
    BlockLayout,
    decode,
    encode,
    signed,
    span,
)


# ---------------------------------------------------------------------------- the wire protocol
def _hex(text: str) -> bytes:
    return bytes(int(x, 16) for x in text.split())


def test_packets_byte_exact_against_the_protocol_documentation():
    # The worked examples of the ROBOTIS Protocol 2.0 e-manual.
    assert P.encode(1, P.Instruction.PING) == _hex("FF FF FD 00 01 03 00 01 19 4E")
    assert P.status_packet(1, 0, bytes([0x06, 0x04, 0x26])) == _hex(
        "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D"
    )
    write = P.encode(1, P.Instruction.WRITE, bytes([0x74, 0x00, 0x00, 0x02, 0x00, 0x00]))
    assert write == _hex("FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89")
    read = P.encode(1, P.Instruction.READ, bytes([0x84, 0x00, 0x04, 0x00]))
    assert read == _hex("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15")
    assert P.status_packet(1, 0, bytes([0xA6, 0, 0, 0])) == _hex(
        "FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0"
    )
    assert P.crc16(_hex("FF FF FD 00 01 03 00 01")) == 0x4E19


def test_crc_matches_the_sdk_on_random_packets():
    ph = PacketHandler(2.0)
    rng = np.random.default_rng(0)
    for _ in range(50):
        data = bytes(rng.integers(0, 256, rng.integers(1, 60)).tolist())
        assert P.crc16(data) == ph.updateCRC(0, list(data), len(data))


def test_byte_stuffing():
    assert P.stuff(bytes([0x55, 0xFF, 0xFF, 0xFD, 0x01])) == bytes(
        [0x55, 0xFF, 0xFF, 0xFD, 0xFD, 0x01]
    )
    body = bytes([0x03, 0xFF, 0xFF, 0xFD, 0xFF, 0xFF, 0xFD])
    assert P.unstuff(P.stuff(body)) == body
    packet = P.encode(1, P.Instruction.WRITE, bytes([0x74, 0x00, 0xFF, 0xFF, 0xFD]))
    assert bytes([0xFF, 0xFF, 0xFD, 0xFD]) in packet[7:]
    (parsed,) = P.PacketParser().feed(packet)
    assert parsed.crc_ok and parsed.params == bytes([0x74, 0x00, 0xFF, 0xFF, 0xFD])


def test_parser_resynchronizes_after_garbage_and_splits_streams():
    parser = P.PacketParser()
    a, b = P.encode(1, P.Instruction.PING), P.encode(2, P.Instruction.PING)
    stream = b"\x00\x13\xff" + a + b"\xfe" + b
    assert [p.id for p in parser.feed(stream[:9])] == []
    assert [p.id for p in parser.feed(stream[9:])] == [1, 2]
    bad = bytearray(a)
    bad[-1] ^= 1
    assert parser.feed(bytes(bad))[0].crc_ok is False


def test_control_table_widths_and_signedness():
    assert signed(0xFFFF, 2) == -1 and signed(0x7FFF, 2) == 32767 and signed(0xFFFFFFFE, 4) == -2
    with Emulator() as emu:
        port, ph = connect(emu)
        emu.set_state((-0.5, 0.0))
        value, result, _ = ph.read4ByteTxRx(port, 1, 132)
        assert result == COMM_SUCCESS
        assert (
            signed(value, 4) == 2048 - 326
        )  # -0.5 rad = -326 ticks, getData/readTxRx are unsigned
        ph.write1ByteTxRx(port, 1, 11, 0)
        ph.write1ByteTxRx(port, 1, 64, 1)
        result, error = ph.write2ByteTxRx(port, 1, 102, (-100) & 0xFFFF)
        assert (result, error) == (COMM_SUCCESS, 0)
        value, _, _ = ph.read2ByteTxRx(port, 1, 102)
        assert signed(value, 2) == -100 and value == 65436
        sizes = {126: 2, 128: 4, 132: 4, 70: 1, 98: 1, 102: 2, 0: 2}
        model, _, _ = ph.read2ByteTxRx(port, 1, 0)
        assert model == 1020 and sizes[0] == 2
        port.closePort()


def test_emulator_device_rules():
    with Emulator() as emu:
        port, ph = connect(emu)
        assert ph.ping(port, 1)[0] == 1020
        assert ph.ping(port, 3)[1] != COMM_SUCCESS  # nobody has ID 3
        assert ph.write1ByteTxRx(port, 1, 11, 0) == (COMM_SUCCESS, 0)
        assert ph.write1ByteTxRx(port, 1, 64, 1) == (COMM_SUCCESS, 0)
        assert ph.write1ByteTxRx(port, 1, 11, 3) == (
            COMM_SUCCESS,
            P.Error.ACCESS,
        )  # EEPROM locked with torque on
        assert ph.write2ByteTxRx(port, 1, 102, 1300) == (
            COMM_SUCCESS,
            P.Error.DATA_LIMIT,
        )  # beyond Current Limit
        assert ph.write2ByteTxRx(port, 1, 126, 5) == (COMM_SUCCESS, P.Error.ACCESS)  # read-only
        # bus watchdog: 20 ms, then silence
        assert ph.write1ByteTxRx(port, 1, 98, 1) == (COMM_SUCCESS, 0)
        time.sleep(0.1)
        assert ph.read1ByteTxRx(port, 1, 98)[0] == 0xFF  # reads -1: tripped
        assert ph.write2ByteTxRx(port, 1, 102, 10) == (
            COMM_SUCCESS,
            P.Error.DATA_RANGE,
        )  # goal writes refused
        assert ph.write1ByteTxRx(port, 1, 98, 0) == (COMM_SUCCESS, 0)
        assert ph.write2ByteTxRx(port, 1, 102, 10) == (COMM_SUCCESS, 0)
        # hardware error: torque off, alert bit on every status, cleared by a reboot
        emu.set_hardware_error(HW_OVERLOAD)
        value, result, error = ph.read1ByteTxRx(port, 1, 70)
        assert value == HW_OVERLOAD and error & P.Error.ALERT
        assert not emu.torque_enabled
        assert ph.write1ByteTxRx(port, 1, 64, 1)[1] & 0x7F == P.Error.ACCESS
        ph.reboot(port, 1)
        assert ph.read1ByteTxRx(port, 1, 70)[:2] == (0, COMM_SUCCESS)
        port.closePort()


def test_emulator_current_control_physics():
    with Emulator() as emu:
        port, ph = connect(emu)
        ph.write1ByteTxRx(port, 1, 11, 0)
        ph.write1ByteTxRx(port, 1, 64, 1)
        units = 20
        for _ in range(400):  # 2 s of 5 ms lock steps
            ph.write2ByteTxRx(port, 1, 102, units)
        tau = 1.78 * units * CURRENT_UNIT_A
        model = emu.model
        # static balance: the motor torque against the springs
        assert model.elastic_force(emu.q)[0] == pytest.approx(tau, rel=1e-3)
        assert emu.t == pytest.approx(2.0)
        port.closePort()


# ---------------------------------------------------------------------------- the env
def _env(emu, tmp_path, **kwargs):
    return open_env(emu, **({"log": tmp_path / "log.csv"} | kwargs))


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_closed_loop_reaches_the_target_and_matches_the_simulation(emulator, tmp_path):
    env = _env(emulator, tmp_path)
    policy = CollocatedPD.for_env(env, K_P=0.5, K_D=0.02, compensation="feedback")
    obs, _ = env.reset(seed=0)
    hw = [obs]
    for _ in range(600):  # 3 s at 5 ms
        obs, *_ = env.step(policy(obs))
        hw.append(obs)
    hw = np.array(hw)
    assert abs(hw[-1, 0] - 0.5) < 5e-3  # at the target within the servo's resolution
    sim = gym.make("softrigid/Testbed-v0", model={"dt": 0.005, "substeps": 5})
    sim_policy = CollocatedPD.for_env(sim, K_P=0.5, K_D=0.02, compensation="feedback")
    obs, _ = sim.reset(seed=0)
    ref = [obs]
    for _ in range(600):
        obs, *_ = sim.step(sim_policy(obs))
        ref.append(obs)
    ref = np.array(ref)
    # Tolerance: quantization of the servo (4096 ticks/rev = 1.5e-3 rad, 2.69 mA = 4.8 mN m).
    assert np.abs(hw[:, :2] - ref[:, :2]).max() < 0.03
    assert np.abs(hw[-100:, :2] - ref[-100:, :2]).max() < 5e-3
    env.close()
    assert not emulator.torque_enabled
    rows = _rows(tmp_path / "log.csv")
    assert len(rows) == 600 and list(rows[0])[:8] == [
        "t",
        "q1",
        "q2",
        "dq1",
        "dq2",
        "tau",
        "held",
        "trial",
    ]


def _steps_until_fault(env, n=50):
    obs, _ = env.reset(seed=0)
    done = 0
    for _ in range(n):
        env.step(np.array([0.02]))
        done += 1
    return done


@pytest.mark.parametrize("fault", ["drop", "corrupt", "short"])
def test_retriable_faults_are_retried_and_the_observation_is_fresh(emulator, tmp_path, fault):
    env = _env(emulator, tmp_path)
    _steps_until_fault(env, 20)
    getattr(emulator, f"{fault}_next")(1)
    obs, _, _, _, info = env.step(np.array([0.02]))
    assert info["retries"] == 1
    q_true = emulator.q
    assert abs(obs[0] - q_true[0]) < 2e-3 and abs(obs[1] - q_true[1]) < 2e-3
    env.close()


@pytest.mark.parametrize(
    ("inject", "message"),
    [
        (lambda emu: emu.set_hardware_error(HW_OVERLOAD), "hardware error: overload"),
        (lambda emu: emu.trip_watchdog(), "bus watchdog tripped"),
        (lambda emu: emu.lose_magnet(), "magnet missing"),
        (lambda emu: emu.silence(2), "no valid status from the bus after 4 tries"),
        (lambda emu: emu.set_delay(0.3), "no valid status"),  # beyond the (patient) timeout
    ],
    ids=["overload", "watchdog", "magnet", "silent-device", "delayed"],
)
def test_faults_stop_the_motor_raise_clearly_and_keep_the_log(emulator, tmp_path, inject, message):
    env = _env(emulator, tmp_path)
    steps = _steps_until_fault(env, 30)
    inject(emulator)
    with pytest.raises(HardwareError, match=message):
        env.step(np.array([0.02]))
    assert not emulator.torque_enabled  # off when the error is raised (confirmed by a fresh read)
    emulator.set_delay(0.0)
    rows = _rows(tmp_path / "log.csv")
    assert len(rows) == steps  # every step up to the fault
    with pytest.raises(HardwareError, match="stopped after a fault"):
        env.step(np.array([0.0]))
    env.close()


def test_close_exception_and_ctrl_c_leave_torque_disabled(emulator, tmp_path):
    env = _env(emulator, tmp_path)
    env.reset(seed=0)
    assert emulator.torque_enabled
    env.close()
    assert not emulator.torque_enabled

    # an exception in the policy, with the env as a context manager
    with pytest.raises(ZeroDivisionError), _env(emulator, tmp_path) as env:
        env.reset(seed=0)
        env.step(np.array([0.01]))
        assert emulator.torque_enabled
        _ = 1 / 0
    assert not emulator.torque_enabled

    # Ctrl-C in the middle of a step
    env = _env(emulator, tmp_path)
    env.reset(seed=0)
    base = env.unwrapped

    def interrupted():
        raise KeyboardInterrupt

    base._wait = interrupted
    with pytest.raises(KeyboardInterrupt):
        env.step(np.array([0.01]))
    assert not emulator.torque_enabled
    env.close()


def test_bad_configuration_is_a_clear_error(emulator, tmp_path):
    with pytest.raises(HardwareConnectionError, match="/dev/ttyNOPE does not exist"):
        gym.make(
            "softrigid/TestbedHardware-v0",
            port="/dev/ttyNOPE",
            calibration=Calibration(),
            watchdog_ms=1000,  # longer than this suite's patient reply timeout (retries allowed)
        )
    with pytest.raises(HardwareConnectionError, match=r"no answer from the servo \(ID 5\)"):
        _env(emulator, tmp_path, motor_id=5)
    with pytest.raises(HardwareConnectionError, match="at 57600 baud .* baud rate"):
        _env(emulator, tmp_path, baudrate=57600)
    with pytest.raises(CalibrationError, match="cannot read calibration file .*missing.toml"):
        _env(emulator, tmp_path, calibration=tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("motor_zero = [1, 2\n")
    with pytest.raises(CalibrationError, match="bad.toml is not valid TOML"):
        _env(emulator, tmp_path, calibration=bad)
    wrong = tmp_path / "wrong.toml"
    wrong.write_text("motor_direction = 2\n")
    with pytest.raises(CalibrationError, match="motor_direction=2: expected 1 or -1"):
        _env(emulator, tmp_path, calibration=wrong)
    with pytest.raises(ValueError, match="not one finite torque"):
        env = _env(emulator, tmp_path)
        env.reset(seed=0)
        env.step(np.array([np.nan]))
    env.close()


def test_calibration_round_trip(tmp_path):
    c = Calibration(motor_zero=100, encoder_zero=-20, motor_direction=-1, torque_constant=1.5)
    assert Calibration.load(c.save(tmp_path / "c.toml")) == c
    assert c.torque(c.current_units(0.3)) == pytest.approx(0.3, abs=1.5 * CURRENT_UNIT_A)


def test_calibrate_walks_the_user_through_zero_and_directions(tmp_path):
    from softrigid.hardware.calibration_procedure import calibrate

    device = Calibration(motor_zero=1500, encoder_zero=3000, encoder_direction=-1)
    with Emulator(calibration=device) as emu:
        emu.set_state((0.0, 0.0))
        poses = iter([(0.0, 0.0), (0.5, 0.0), (0.5, 0.5)])
        answers = iter(["", "", "", "1.7"])

        def ask(prompt: str) -> str:
            answer = next(answers)
            if prompt == "> ":
                emu.set_state(next(poses))
            return answer

        said = []
        calibration = calibrate(emu.port, out=tmp_path / "cal.toml", ask=ask, say=said.append)
    assert calibration == Calibration(
        motor_zero=1500,
        encoder_zero=3000,
        motor_direction=1,
        encoder_direction=-1,
        torque_constant=1.7,
    )
    assert Calibration.load(tmp_path / "cal.toml") == calibration
    assert any("counter-clockwise" in s for s in said)


def test_calibrated_env_reads_true_angles_with_a_filtered_encoder_velocity(tmp_path):
    cal = Calibration(motor_zero=100, encoder_zero=-50, motor_direction=-1, encoder_direction=-1)
    with Emulator(calibration=cal, encoder_velocity=False) as emu:
        env = _env(emu, tmp_path, calibration=cal, encoder_velocity="filter")
        obs, _ = env.reset(seed=0)
        for _ in range(100):
            obs, *_ = env.step(np.array([0.05]))
        q = emu.q
        assert abs(obs[0] - q[0]) < 2e-3 and abs(obs[1] - q[1]) < 2e-3
        assert obs[1] > 0.05  # link 2 dragged along, counted positive despite the reversed encoder
        env.close()


def test_realtime_emulator_and_paced_loop(tmp_path):
    with Emulator(mode="realtime") as emu:
        env = _env(emu, tmp_path, control_hz=200)
        env.reset(seed=0)
        start = time.perf_counter()
        for _ in range(100):
            _, _, _, _, info = env.step(np.array([0.02]))
        elapsed = time.perf_counter() - start
        assert 0.45 < elapsed < 1.5  # paced at 200 Hz
        assert "overruns" in info and emu.t > 0.4
        env.close()


def test_hardware_env_has_the_simulated_spaces(emulator, tmp_path):
    env = _env(emulator, tmp_path)
    sim = gym.make("softrigid/Testbed-v0")
    assert env.observation_space == sim.observation_space
    assert env.action_space == sim.action_space
    env.close()  # one env at a time on a port (it is locked)
    force = _env(emulator, tmp_path, task="force")
    assert force.observation_space == gym.make("softrigid/TestbedForce-v0").observation_space
    force.close()


def test_sync_read_of_both_devices_through_the_sdk(emulator):
    port = PortHandler(emulator.port)
    port.openPort()
    port.setBaudRate(1_000_000)
    reader = GroupSyncRead(port, PacketHandler(2.0), 132, 4)
    reader.addParam(1)
    reader.addParam(2)
    assert reader.txRxPacket() == COMM_SUCCESS
    assert reader.getData(1, 132, 4) == 2048 and reader.getData(2, 132, 4) == 1024
    port.closePort()


def test_no_calibration_warns():
    with Emulator() as emu, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(
            "softrigid/TestbedHardware-v0", port=emu.port, log=None, control_hz=0, watchdog_ms=1000
        )
        env.close()
    assert any("without a calibration" in str(w.message) for w in caught)


# ---------------------------------------------------------------------------- control table, bus
def test_the_control_table_is_the_spec():
    # docs/hardware.md's register map, restated once here as the check of the one table the code reads.
    spec = {
        "model_number": (0, 2),
        "id": (7, 1),
        "baud_rate": (8, 1),
        "return_delay_time": (9, 1),
        "drive_mode": (10, 1),
        "operating_mode": (11, 1),
        "current_limit": (38, 2),
        "torque_enable": (64, 1),
        "hardware_error_status": (70, 1),
        "bus_watchdog": (98, 1),
        "goal_current": (102, 2),
        "present_current": (126, 2),
        "present_velocity": (128, 4),
        "present_position": (132, 4),
        "present_input_voltage": (144, 2),
        "present_temperature": (146, 1),
    }
    assert {name: (XM430[name].address, XM430[name].size) for name in spec} == spec
    assert XM430["goal_current"].signed and XM430["present_current"].signed
    assert {n: (i.address, i.size) for n, i in ENCODER.items() if i.address >= 64} == {
        "magnet_status": (70, 1),
        "realtime_tick": (120, 2),
        "present_velocity": (128, 4),
        "present_position": (132, 4),
    }
    assert (
        (READ_START, READ_LENGTH)
        == (64, 72)
        == span(XM430["torque_enable"], XM430["present_position"])
    )


def test_block_decoding_matches_item_by_item():
    rng = np.random.default_rng(1)
    for table in (XM430, ENCODER):
        layout = BlockLayout(READ_START, READ_LENGTH, table)
        for _ in range(20):
            block = bytes(rng.integers(0, 256, READ_LENGTH).tolist())
            values = layout.decode(list(block))  # as GroupSyncRead.data_dict holds it
            inside = [
                i for i in table.values() if READ_START <= i.address < READ_START + READ_LENGTH
            ]
            assert set(values) == {i.name for i in inside}
            for item in inside:
                assert values[item.name] == decode(block, READ_START, item)
    assert decode(bytes([0xFE, 0xFF, 0xFF, 0xFF]), 132, XM430["present_position"]) == -2
    assert decode(bytes([0xFE, 0xFF]), 120, XM430["realtime_tick"]) == 0xFFFE  # unsigned
    assert encode(XM430["goal_current"], -100) == (65436).to_bytes(2, "little")
    with pytest.raises(OverflowError):
        encode(XM430["goal_current"], 40000)
    with pytest.raises(ValueError, match="not inside"):
        decode(bytes(4), 130, XM430["present_position"])
    with pytest.raises(ValueError, match="expected 72"):
        BlockLayout(READ_START, READ_LENGTH, XM430).decode(bytes(36))


def test_bus_api_against_the_emulator():
    with Emulator() as emu:
        emu.set_state((0.5, -0.25))
        bus = TestbedBus(emu.port, watchdog_ms=0, current_limit=500)
        assert bus.is_open and not emu.torque_enabled  # configured with torque off
        assert emu.motor.get("operating_mode") == 0 and emu.motor.get("return_delay_time") == 0
        assert emu.motor.get("current_limit") == 500
        bus.enable_torque()
        assert emu.torque_enabled
        assert bus.write_goal_current(-20) == -20
        # a sync write has no reply: the read after it is what shows it arrived
        assert bus.read().motor["goal_current"] == -20
        assert bus.write_goal_current(5000) == 500  # clamped to the Current Limit
        status = bus.read()
        cal = Calibration()
        assert status.retries == 0 and status.motor["present_current"] == 500
        assert cal.motor_angle(status.motor["present_position"]) == pytest.approx(
            emu.q[0], abs=2e-3
        )
        assert cal.encoder_angle(status.encoder["present_position"]) == pytest.approx(
            emu.q[1], abs=2e-3
        )
        emu.lose_magnet(MAGNET_WEAK)
        with pytest.raises(HardwareError, match="magnet too weak"):
            bus.read()
        bus.close()
        assert not bus.is_open and not emu.torque_enabled
        bus.close()  # twice is fine


# ---------------------------------------------------------------------------- reward, calibration
def test_reward_weights_are_the_step_contracts(emulator, tmp_path):
    weights = {"error": 2.0, "velocity": 0.5, "torque": 3.0}
    env = _env(emulator, tmp_path, reward_weights=weights)
    assert env.unwrapped.reward_weights == weights
    obs, _ = env.reset(seed=0)

    def terms(obs, info, weights):
        error = np.array([[obs[0] - obs[4]]])
        limit = np.array([env.unwrapped.torque_limit])
        return reward_terms(error, obs[None, 2:4], info["tau"][None], limit, weights)

    for k in range(30):
        obs, reward, _, _, info = env.step(np.array([0.05 * np.sin(0.3 * k)]))
        expected = terms(obs, info, weights)
        got = (info["reward_error"], info["reward_velocity"], info["reward_torque"])
        assert got == tuple(float(r[0]) for r in expected)
        assert reward == sum(got)
    default = terms(obs, info, REWARD_WEIGHTS)
    assert info["reward_torque"] == pytest.approx(3000 * float(default[2][0]))
    env.close()
    env = _env(emulator, tmp_path, reward_weights={"torque": 0.0})
    assert env.unwrapped.reward_weights == dict(REWARD_WEIGHTS) | {"torque": 0.0}
    env.reset(seed=0)
    assert env.step(np.array([0.1]))[4]["reward_torque"] == 0.0
    env.close()


@pytest.mark.parametrize(
    ("weights", "error", "message"),
    [
        ({"speed": 1.0}, ValueError, "unknown term 'speed'"),
        (
            {"error": -1.0},
            ValueError,
            r"reward_weights\['error'\]=-1.0 is out of range; expected a finite number >= 0",
        ),
        ({"torque": float("nan")}, ValueError, r"reward_weights\['torque'\]=nan is not finite"),
        ({"error": 1e300}, ValueError, r"reward_weights\['error'\]=1e\+300 is out of range"),
        ([1.0, 0.01], TypeError, "expected a dict"),
    ],
)
def test_bad_reward_weights_fail_before_the_bus(emulator, tmp_path, weights, error, message):
    with pytest.raises(error, match=message):
        _env(emulator, tmp_path, reward_weights=weights)
    assert emulator.packets == 0  # not one byte went on the bus


def test_calibration_inverses():
    c = Calibration(motor_zero=300, encoder_zero=-7, motor_direction=-1, encoder_direction=-1)
    half_tick = np.pi / TICKS_PER_REV
    for angle in (-2.0, -0.3, 0.0, 0.7, 5.0):
        assert c.motor_angle(c.motor_ticks(angle)) == pytest.approx(angle, abs=half_tick)
        assert c.encoder_angle(c.encoder_ticks(angle)) == pytest.approx(angle, abs=half_tick)
        assert c.motor_velocity(c.motor_velocity_units(angle)) == pytest.approx(
            angle, abs=VELOCITY_UNIT_RAD_S / 2
        )
        assert c.encoder_velocity(c.encoder_velocity_units(angle)) == pytest.approx(
            angle, abs=VELOCITY_UNIT_RAD_S / 2
        )
    assert c.motor_ticks(0.0) == 300 and c.motor_ticks(2 * np.pi) == 300 - TICKS_PER_REV


def test_emulator_reports_its_physics_through_its_calibration(tmp_path):
    device = Calibration(
        motor_zero=300,
        encoder_zero=3900,
        motor_direction=-1,
        encoder_direction=-1,
        torque_constant=1.2,
        torque_offset=0.01,
    )
    with Emulator(calibration=device.save(tmp_path / "device.toml")) as emu:
        assert emu.calibration == device
        port, ph = connect(emu)
        emu.set_state((0.5, -0.25), (1.0, -2.0))
        reader = GroupSyncRead(port, ph, 128, 8)  # Present Velocity and Position
        reader.addParam(1)
        reader.addParam(2)
        assert reader.txRxPacket() == COMM_SUCCESS
        assert signed(reader.getData(1, 132, 4), 4) == device.motor_ticks(0.5) == 300 - 326
        assert signed(reader.getData(2, 132, 4), 4) == device.encoder_ticks(-0.25) == 3900 + 163
        assert signed(reader.getData(1, 128, 4), 4) == device.motor_velocity_units(1.0) < 0
        assert signed(reader.getData(2, 128, 4), 4) == device.encoder_velocity_units(-2.0) > 0
        ph.write1ByteTxRx(port, 1, 11, 0)
        ph.write1ByteTxRx(port, 1, 64, 1)
        ph.write2ByteTxRx(port, 1, 102, 40)
        assert (
            emu.motor_torque()
            == device.torque(40)
            == pytest.approx(-1.2 * 40 * CURRENT_UNIT_A + 0.01)
        )
        ph.write1ByteTxRx(port, 1, 64, 0)
        port.closePort()

    # The env with the device's calibration reads the angles of the emulated physics and gets the
    # torques it asks for (static balance against the springs).
    with Emulator(calibration=device) as emu:
        env = _env(emu, tmp_path, calibration=device)
        env.reset(seed=0)
        for _ in range(400):
            obs, *_ = env.step(np.array([0.1]))
        q = emu.q
        assert abs(obs[0] - q[0]) < 2e-3 and abs(obs[1] - q[1]) < 2e-3
        assert q[0] > 0.05  # driven the way the env asked despite the reversed servo
        assert emu.model.elastic_force(q)[0] == pytest.approx(0.1, abs=2e-3)
        env.close()
