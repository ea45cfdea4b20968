"""``softrigid emulate``: the command's options and its run."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import TYPE_CHECKING

from ..checks import UsageError, number_type
from .common import add_number

#: the most replies ``--drop`` takes: 50 s of the control loop at 200 Hz (the env retries a step 3
#: times, a PING at connect 3 times); more is a bus that never answers
MAX_DROP = 10_000

if TYPE_CHECKING:
    from softrigid.hardware.emulator import Emulator


def _baudrate(text: str) -> int:
    """One of the XM430's baud rates (bit/s); the refusal lists them."""
    from softrigid.hardware.control_table import baud_rates_text, check_baudrate

    try:
        return check_baudrate(int(text))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected one of {baud_rates_text()} (bit/s), got {text!r}"
        ) from None


def add_baudrate(parser: argparse.ArgumentParser) -> None:
    """``--baudrate``: the bus's bit/s, one of the XM430's rates (``emulate`` and ``calibrate``)."""
    parser.add_argument(
        "--baudrate", type=_baudrate, default=1_000_000, help="bit/s of the bus, an XM430's rate"
    )


def _bus_ids(text: str) -> list[int]:
    from softrigid.hardware.emulator import parse_ids

    try:
        return parse_ids(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _encoder_id(text: str) -> int | None:
    from softrigid.hardware.emulator import id_or_none

    try:
        return id_or_none(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _lockstep_dt(text: str) -> float:
    """s of physics per goal write: > 0, and a control step as the robots take one (10 us to 1 s,
    ``robot_params.BOUNDS["dt"]``): 1e-12 advanced nothing, 1e9 was 31 years a write."""
    from softrigid.envs.robot_params import BOUNDS

    number_type(0, low_open=True)(text)  # not a number, or <= 0, refused in those words
    return number_type(*BOUNDS["dt"])(text)


def reply_timeout_s(baudrate: int) -> float:
    """s the SDK waits for the shortest status packet (11 bytes) at ``baudrate``: a ``--delay``
    at or above it makes every reply late, and nothing can connect."""
    from softrigid.hardware.bus import reply_timeout_ms

    return reply_timeout_ms(baudrate, 11) / 1000


def _effects(text: str) -> str | dict[str, None] | None:
    """``none`` (the ideal plant), a preset of the twin's effects (``testbed``), or effect names
    separated by commas (``motor,friction``: those effects with the data file's values)."""
    from softrigid.envs.effects import EFFECT_NAMES, load_effects

    if text.strip().lower() in ("none", ""):
        return None
    names = [part.strip() for part in text.split(",") if part.strip()]
    spec: str | dict[str, None] = (
        {name: None for name in names} if len(names) > 1 or names[0] in EFFECT_NAMES else text
    )
    try:
        load_effects(spec)
    except (TypeError, ValueError) as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return spec


HELP = "serve an emulated XM430-W350 and encoder board on a pty (prints the device path)"
DESCRIPTION = (
    "A software testbed on a pseudo-terminal: Protocol 2.0, the two devices' control "
    "tables and the testbed's physics. Connect to the printed path as to /dev/ttyUSB0."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``softrigid emulate``."""
    parser.add_argument(
        "--mode",
        choices=["lockstep", "realtime"],
        default="lockstep",
        help="physics advanced per goal write, or with the wall clock",
    )
    parser.add_argument(
        "--lockstep-dt",
        type=_lockstep_dt,
        default=0.005,
        help="s of physics per goal write (lockstep), 1e-5 to 1",
    )
    add_baudrate(parser)
    parser.add_argument(
        "--coupling", default="linear", help="the emulated silicone's coupling model"
    )
    add_number(parser, "--motor-id", 0, 252, integer=True, default=1, help="the XM430's bus ID")
    parser.add_argument(
        "--motor-ids",
        type=_bus_ids,
        default=None,
        help="several servos' bus IDs, e.g. 1,3 (overrides --motor-id; default: --motor-id)",
    )
    parser.add_argument(
        "--encoder-id",
        type=_encoder_id,
        default=2,
        help="the encoder board's bus ID, or none for a bus without one",
    )
    parser.add_argument(
        "--calibration",
        default=None,
        help="a calibration TOML file the emulator reports its physics through (default: the "
        "datasheet defaults)",
    )
    parser.add_argument(
        "--no-encoder-velocity", action="store_true", help="the encoder board reports velocity 0"
    )
    parser.add_argument(
        "--effects",
        type=_effects,
        default=None,
        help="the testbed twin's unmodeled effects, as Testbed-v0 takes them: none (default, the "
        "ideal plant), testbed (motor curve, friction, backlash, viscoelastic silicone, encoder, "
        "latency), or effect names separated by commas, e.g. motor,friction",
    )
    add_number(
        parser,
        "--delay",
        0,
        default=0.0,
        help="s before every reply (a fault), below the SDK's reply timeout (34 ms at 1 Mbit/s)",
    )
    add_number(
        parser,
        "--drop",
        0,
        MAX_DROP,
        integer=True,
        default=0,
        help=f"drop this many replies first (a fault), at most {MAX_DROP:,}",
    )


def make_emulator(args: argparse.Namespace) -> Emulator:
    """The emulator of parsed :func:`add_arguments` options, its faults set, not yet open; a
    servo id that is the encoder board's is refused naming both options (and their defaults)."""
    from softrigid.hardware.emulator import Emulator

    motor_ids = args.motor_ids
    board = args.encoder_id
    if motor_ids and board in motor_ids:
        raise UsageError(
            f"--motor-ids {','.join(map(str, motor_ids))} includes {board}, the encoder board's id "
            "(--encoder-id, default 2): give the board another id with --encoder-id, or "
            "--encoder-id none for a bus without it"
        )
    if not motor_ids and board == args.motor_id:
        raise UsageError(
            f"--motor-id and --encoder-id are both {board} (defaults 1 and 2): the servo and the "
            "encoder board each need their own bus id"
        )
    timeout = reply_timeout_s(args.baudrate)
    if args.delay >= timeout:
        raise UsageError(
            f"--delay {args.delay:g} s is not below the bus's reply timeout, {1000 * timeout:.1f} "
            f"ms at {args.baudrate} baud (the SDK's for the shortest status packet): every reply "
            f"would come late and no program could connect; give --delay < {timeout:.4f}"
        )
    emu = Emulator(
        coupling=args.coupling,
        motor_ids=motor_ids,
        motor_id=None if motor_ids else args.motor_id,  # --motor-ids wins
        encoder_id=args.encoder_id,
        baudrate=args.baudrate,
        mode=args.mode,
        lockstep_dt=args.lockstep_dt,
        calibration=args.calibration,
        encoder_velocity=not args.no_encoder_velocity,
        effects=args.effects,
    )
    emu.set_delay(args.delay)
    emu.drop_next(args.drop)
    return emu


def run(args: argparse.Namespace, out: Callable[[str], None] | None = None) -> int:
    """Serve an emulator made from parsed :func:`add_arguments` options until Ctrl-C."""
    from softrigid.envs import warm_up

    say = out or (lambda line: print(line, flush=True))
    emu = make_emulator(args)

    warm_up()  # compile the physics now (a cold cache takes seconds), not on the first packet
    port = emu.open()
    say(f"device ready at {port}")
    motors = ",".join(str(m.id) for m in emu.motors)
    board = "no encoder board" if emu.encoder is None else f"encoder board ID {emu.encoder.id}"
    say(f"  XM430-W350 ID {motors}, {board}, {args.baudrate} baud, {args.mode}; Ctrl-C stops")
    twin = "the ideal plant" if emu.effects is None else ", ".join(emu.effects.names)
    say(f"  effects: {twin}")
    try:
        emu.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        emu.stop()
    return 0
