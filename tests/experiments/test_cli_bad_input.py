"""Cross-cutting: every refusal of the ``softrigid`` command: exit status 2, one line on stderr naming what was
wrong and what is accepted, no traceback, and no file changed.

Each row of ``CASES``: an id, the command line (``{tmp}`` is the test's folder, also the working
directory), the files to create first, and a fragment of the message. The files of the folder are
compared before and after, byte for byte.
"""

from __future__ import annotations

import hashlib
import math
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest
from softrigid.experiments.checks import (
    UsageError,
    check_env_id,
    check_number,
    check_output_dir,
    check_output_file,
    check_policy_for_env,
    next_free_dir,
)
from softrigid.experiments.cli import main
from softrigid.experiments.commands import reproduce as reproduce_command
from softrigid.experiments.commands.common import parse_env_kwargs

HW = "softrigid/TestbedHardware-v0"
LOG_HEADER = "t,q1,q2,dq1,dq2,tau,held,trial\n"


def _log(rows) -> str:
    """A trial log of static samples: rows of (q1, q2, tau, held, trial), t advancing 0.01 s a
    row within each trial (identify refuses a trial whose t never advances)."""
    seen: dict[object, int] = {}
    lines = []
    for q1, q2, tau, h, tr in rows:
        k = seen[tr] = seen.get(tr, -1) + 1
        lines.append(f"{0.01 * k:g},{q1},{q2},0,0,{tau},{h},{tr}\n")
    return LOG_HEADER + "".join(lines)


def _static_log(held_pattern) -> str:
    """Static samples of a linear testbed (k = 0.25, k_d1 = 0.05, k_d2 = 0.05), one per trial;
    ``held_pattern(i)`` says whether trial i is held (link 2 at 0) or free."""
    rows = []
    for i, q1 in enumerate(np.linspace(-1.0, 1.0, 12)):
        held = held_pattern(i)
        q2 = 0.0 if held else 0.25 / 0.30 * q1
        tau = 0.05 * q1 + 0.25 * (q1 - q2)
        for j in range(3):  # three samples per trial, a little measurement noise
            e = 1e-3 * (j - 1)
            rows.append((q1 + e, q2 - e, tau + e, int(held), i))
    return _log(rows)


HELD_ONLY = _static_log(lambda i: True)
FREE_ONLY = _static_log(lambda i: False)
ONE_TRIAL = _log([(0.5, 0.0, 0.15 + 1e-3 * j, 1, 0) for j in range(5)])
GOOD_LOG = _static_log(lambda i: i % 2 == 0)
# a spreadsheet's export with a second tau (say, the commanded one) after set_point
TWO_TAUS = "t,q1,q2,dq1,dq2,tau,held,trial,tau\n" + "".join(
    line + ",0.0\n" for line in GOOD_LOG.splitlines()[1:]
)
_rows = GOOD_LOG.splitlines()
_cells = _rows[1].split(",")
UNDERSCORE_TAU = "\n".join([_rows[0], ",".join([*_cells[:5], "1_000", *_cells[6:]]), *_rows[2:]])
HALF_TRIAL = "\n".join([_rows[0], _rows[1].rsplit(",", 1)[0] + ",0.5", *_rows[2:]]) + "\n"


class SymLink(str):
    """A file of a case that is a symbolic link to this path (which may not exist)."""


# (id, argv, files to create first {name: text, bytes or SymLink}, fragment of the message)
CASES = [
    # env ids: the ids of `softrigid list`, and the ones each command serves
    (
        "evaluate-unknown-env",
        ["evaluate", "softrigid/Nope-v0", "--policy", "zero"],
        {},
        "unknown env id 'softrigid/Nope-v0'; the ids are those of `softrigid list`: "
        "softrigid/Finger-v0, softrigid/Flipper-v0, softrigid/Testbed-v0, "
        "softrigid/TestbedForce-v0, softrigid/TestbedHardware-v0",
    ),
    ("certify-unknown-env", ["certify", "Nope-v0"], {}, "unknown env id 'Nope-v0'"),
    ("collect-unknown-env", ["collect", "CartPole-v1"], {}, "unknown env id 'CartPole-v1'"),
    (
        "evaluate-env-without-namespace",
        ["evaluate", "Finger-v0", "--policy", "zero"],
        {},
        "(did you mean softrigid/Finger-v0?)",
    ),
    (
        "force-pid-on-finger",
        ["evaluate", "softrigid/Finger-v0", "--policy", "force-pid"],
        {},
        "--policy force-pid serves the force task: softrigid/TestbedForce-v0, and "
        "softrigid/TestbedHardware-v0 with --env-kwargs task=force; softrigid/Finger-v0 is not",
    ),
    (
        "force-pid-on-hardware-regulation",
        ["evaluate", HW, "--policy", "force-pid", "--env-kwargs", "port='/dev/nonexistent'"],
        {},
        "softrigid/TestbedHardware-v0 is not a force task",
    ),
    (
        "pd-on-force-task",
        ["evaluate", "softrigid/TestbedForce-v0", "--policy", "pd:feedback"],
        {},
        "is the force task: use --policy force-pid there",
    ),
    (
        "unknown-policy",
        ["evaluate", "softrigid/Finger-v0", "--policy", "pd:full"],
        {},
        "policy 'pd:full' is not known; choose one of: pd:feedforward",
    ),
    (
        "collect-on-finger",
        ["collect", "softrigid/Finger-v0"],
        {},
        "collect does not serve softrigid/Finger-v0; it serves softrigid/Testbed-v0 and "
        "softrigid/TestbedHardware-v0",
    ),
    (
        "collect-on-force-task",
        ["collect", "softrigid/TestbedForce-v0"],
        {},
        "collect does not serve softrigid/TestbedForce-v0",
    ),
    (
        "collect-hardware-force-task",
        ["collect", HW, "--env-kwargs", "task='force'", "port='/dev/nonexistent'"],
        {},
        "collect runs the hardware env's regulation task",
    ),
    (
        "collect-clamp-kwarg",
        ["collect", "softrigid/Testbed-v0", "--env-kwargs", "clamp=0.2"],
        {},
        "collect clamps link 2 itself in the held trials; set where with --held-angle",
    ),
    (
        "certify-hardware",
        ["certify", HW],
        {},
        "certify does not serve softrigid/TestbedHardware-v0",
    ),
    (
        "certify-force-task",
        ["certify", "softrigid/TestbedForce-v0"],
        {},
        "it serves softrigid/Finger-v0, softrigid/Flipper-v0 and softrigid/Testbed-v0",
    ),
    # numbers: finite, of the right kind, in range
    (
        "certify-negative-samples",
        ["certify", "softrigid/Testbed-v0", "--samples", "-5"],
        {},
        "argument --samples: '-5' is out of range; expected an integer >= 1",
    ),
    (
        "certify-samples-not-int",
        ["certify", "softrigid/Testbed-v0", "--samples", "2.5"],
        {},
        "argument --samples: '2.5': expected an integer >= 1",
    ),
    (
        "certify-nan-range",
        ["certify", "softrigid/Testbed-v0", "--q-range", "nan"],
        {},
        "argument --q-range: 'nan' is not finite; expected a finite number > 0",
    ),
    (
        "collect-nan-noise",
        ["collect", "softrigid/Testbed-v0", "--noise-q", "nan"],
        {},
        "argument --noise-q: 'nan' is not finite; expected a finite number >= 0",
    ),
    (
        "collect-negative-noise",
        ["collect", "softrigid/Testbed-v0", "--noise-tau", "-0.1"],
        {},
        "argument --noise-tau: '-0.1' is out of range; expected a finite number >= 0",
    ),
    (  # probe 5 row 11: the env's refusal named its kwarg clamp, not the option given
        "collect-held-angle-out-of-range",
        ["collect", "softrigid/Testbed-v0", "--trials", "2", "--held-angle", "1e9"],
        {},
        "argument --held-angle: '1e9' is out of range; expected a finite number >= -3.14159 "
        "and <= 3.14159",
    ),
    (
        "collect-held-angle-below-range",
        ["collect", "softrigid/Testbed-v0", "--held-angle", "-4"],
        {},
        "argument --held-angle: '-4' is out of range",
    ),
    (  # probe 5 (low): gymnasium's "was raised from the environment creator" suffix
        "collect-env-kwargs-unknown",
        ["collect", "softrigid/Testbed-v0", "--env-kwargs", "bogus=1"],
        {},
        "--env-kwargs bogus=1: TestbedEnv got unexpected argument(s) 'bogus'; accepted: coupling,",
    ),
    (
        "collect-underscore-in-a-number",  # float() reads 1_0 as 10
        ["collect", "softrigid/Testbed-v0", "--trials", "1_0"],
        {},
        "argument --trials: '1_0': expected an integer >= 2",
    ),
    (
        "collect-one-trial",
        ["collect", "softrigid/Testbed-v0", "--trials", "1"],
        {},
        "argument --trials: '1' is out of range; expected an integer >= 2",
    ),
    (
        "collect-range-reversed",
        ["collect", "softrigid/Testbed-v0", "--range", "1", "-1"],
        {},
        "argument --range: '1 -1': expected LOW < HIGH",  # was angle_range=(1.0, -1.0): ...
    ),
    (
        "collect-range-empty",
        ["collect", "softrigid/Testbed-v0", "--range", "0.5", "0.5"],
        {},
        "argument --range: '0.5 0.5': expected LOW < HIGH",
    ),
    (
        "collect-max-episode-steps",  # was ignored, and recorded in run.yml as if applied
        ["collect", "softrigid/Testbed-v0", "--trials", "4", "--out", "t.csv"]
        + ["--env-kwargs", "max_episode_steps=5"],
        {},
        "--env-kwargs max_episode_steps=5: collect runs each trial until both links are static",
    ),
    (
        "collect-range-inf",
        ["collect", "softrigid/Testbed-v0", "--range", "-1", "inf"],
        {},
        "argument --range: 'inf' is not finite",
    ),
    (
        "collect-range-beyond-reach",
        ["collect", "softrigid/Testbed-v0", "--range", "-100", "100", "--out", "k.csv"],
        {},
        "--range -100 100 rad: set points outside what link 1 can reach, the testbed's "
        "angle_limits (-2.5, 2.5)",
    ),
    (
        "collect-range-beyond-the-model",
        ["collect", "softrigid/Testbed-v0", "--range", "-1.6", "1.2"]
        + ["--env-kwargs", "coupling=neo_hookean"],
        {},
        "the held trials would settle at delta = q1 - q2 from -1.6 to 1.2 rad, outside the "
        "neo_hookean coupling's valid range (-1.571, 1.571) rad",
    ),
    (
        "collect-held-angle-moves-delta-beyond-the-model",
        ["collect", "softrigid/Testbed-v0", "--held-angle", "-0.5"]
        + ["--env-kwargs", "coupling=neo_hookean"],
        {},
        "from -0.7 to 1.7 rad, outside the neo_hookean coupling's valid range",
    ),
    (
        "collect-held-angle-beyond-reach",
        ["collect", "softrigid/Testbed-v0", "--held-angle", "3"],
        {},
        "--held-angle 3 rad: outside what link 2 can be held at",
    ),
    (
        "evaluate-episode-without-end",
        ["evaluate", "softrigid/Finger-v0", "--policy", "zero"]
        + ["--env-kwargs", "max_episode_steps=-1"],
        {},
        "--env-kwargs max_episode_steps=-1 is out of range; expected an integer >= 1",
    ),
    (
        "evaluate-episode-of-no-step",
        ["evaluate", "softrigid/Finger-v0", "--policy", "zero"]
        + ["--env-kwargs", "max_episode_steps=0"],
        {},
        "max_episode_steps=0 is out of range",
    ),
    (
        "collect-held-angle-nan",
        ["collect", "softrigid/Testbed-v0", "--held-angle", "nan"],
        {},
        "argument --held-angle: 'nan' is not finite",
    ),
    (
        "evaluate-zero-episodes",
        ["evaluate", "softrigid/Finger-v0", "--policy", "zero", "--episodes", "0"],
        {},
        "argument --episodes: '0' is out of range; expected an integer >= 1",
    ),
    (
        "evaluate-negative-seed",
        ["evaluate", "softrigid/Finger-v0", "--policy", "zero", "--seed", "-1"],
        {},
        "argument --seed: '-1' is out of range; expected an integer >= 0",
    ),
    (
        "evaluate-nan-gain",
        ["evaluate", "softrigid/Finger-v0", "--policy", "pd:none", "--kp", "1,nan"],
        {},
        "argument --kp: '1,nan': expected finite numbers >= 0",
    ),
    # gains: named by option, > 0 where the PD law needs it, and used by a chosen policy
    (
        "evaluate-zero-kp",  # was "K_P=0.0 is invalid: ... positive definite", late
        ["evaluate", "softrigid/Finger-v0", "--policy", "pd:feedforward", "--kp", "0"],
        {},
        "argument --kp: '0' is out of range for pd:feedforward; expected a number > 0",
    ),
    (
        "evaluate-zero-kd-diagonal",
        ["evaluate", "softrigid/Finger-v0", "--policy", "pd:none", "--kd", "1,0"],
        {},
        "argument --kd: '1,0' is out of range for pd:none; expected a number > 0",
    ),
    (
        "evaluate-kp-diagonal-too-long",  # was "K_P=[1.0, 2.0, 3.0] has 3 entries"
        ["evaluate", "softrigid/Finger-v0", "--policy", "zero", "--policy", "pd:none"]
        + ["--kp", "1,2,3"],
        {},
        "argument --kp: '1,2,3' has 3 entries; softrigid/Finger-v0 has 2 actuated joints",
    ),
    (
        "evaluate-kp-diagonal-on-one-joint",
        ["evaluate", "softrigid/Testbed-v0", "--policy", "pd:none", "--kp", "1,2"],
        {},
        "argument --kp: '1,2' has 2 entries; softrigid/Testbed-v0 has 1 actuated joint",
    ),
    (
        "force-pid-kp-diagonal",  # was "K_P=[1.0, 2.0] is not a number"
        ["evaluate", "softrigid/TestbedForce-v0", "--policy", "force-pid", "--kp", "1,2"],
        {},
        "argument --kp: '1,2': force-pid takes a single number",
    ),
    (
        "evaluate-ki-without-force-pid",  # was recorded in run.yml's gains, unused
        ["evaluate", "softrigid/Finger-v0", "--policy", "pd:feedforward", "--ki", "5"],
        {},
        "argument --ki: K_I is a gain of force-pid only (or an sb3 agent's residual base), and "
        "none of the chosen policies (pd:feedforward) uses it",
    ),
    (
        "evaluate-kp-with-zero",
        ["evaluate", "softrigid/Finger-v0", "--policy", "zero", "--policy", "random"]
        + ["--kp", "5"],
        {},
        "argument --kp: K_P is a gain of pd:* and force-pid only (or an sb3 agent's residual "
        "base), and none of the chosen policies (zero, random) uses it",
    ),
    (
        "certify-zero-kd",  # was "K_D=array([[0., 0.], [0., 0.]]) is invalid", late
        ["certify", "softrigid/Finger-v0", "--kd", "0"],
        {},
        "argument --kd: '0' is out of range; expected a number > 0",
    ),
    (
        "certify-zero-kp-diagonal",
        ["certify", "softrigid/Finger-v0", "--kp", "2,0"],
        {},
        "argument --kp: '2,0' is out of range; expected a number > 0",
    ),
    (
        "evaluate-policy-twice",  # was one row, the second dropped without a word
        ["evaluate", "softrigid/Finger-v0", "--policy", "zero", "--policy", "zero"],
        {},
        "--policy zero is given twice; give each policy once",
    ),
    (
        "evaluate-hardware-without-port",  # was a gymnasium UserWarning and its source line first
        ["evaluate", HW, "--policy", "zero", "--env-kwargs", "max_episode_steps=50"]
        + ["port='/dev/softrigid-nonexistent'"],
        {},
        "serial port /dev/softrigid-nonexistent does not exist",
    ),
    (
        "evaluate-negative-ki",
        ["evaluate", "softrigid/TestbedForce-v0", "--policy", "force-pid", "--ki", "-1"],
        {},
        "argument --ki: '-1' is out of range",
    ),
    (
        "identify-nan-joint-stiffness",
        ["identify", "t.csv", "--joint-stiffness", "nan"],
        {"t.csv": GOOD_LOG},
        "argument --joint-stiffness: 'nan' is not finite; expected a finite number >= 0",
    ),
    (
        "identify-negative-joint-stiffness",
        ["identify", "t.csv", "--joint-stiffness", "-0.1"],
        {"t.csv": GOOD_LOG},
        "argument --joint-stiffness: '-0.1' is out of range",
    ),
    (
        "identify-zero-folds",
        ["identify", "t.csv", "--folds", "0"],
        {"t.csv": GOOD_LOG},
        "argument --folds: '0' is out of range; expected an integer >= 2",
    ),
    (
        "identify-one-fold",
        ["identify", "t.csv", "--folds", "1"],
        {"t.csv": GOOD_LOG},
        "argument --folds: '1' is out of range",
    ),
    (
        "identify-zero-static-velocity",
        ["identify", "t.csv", "--static-velocity", "0"],
        {"t.csv": GOOD_LOG},
        "argument --static-velocity: '0' is out of range; expected a finite number > 0",
    ),
    (
        "identify-negative-link-length",
        ["identify", "t.csv", "--link-lengths", "0.08", "-1"],
        {"t.csv": GOOD_LOG},
        "argument --link-lengths: '-1' is out of range",
    ),
    (
        "identify-nan-delta-max",
        ["identify", "t.csv", "--delta-max", "nan"],
        {"t.csv": GOOD_LOG},
        "argument --delta-max: 'nan' is not finite",
    ),
    (
        "emulate-zero-step",
        ["emulate", "--lockstep-dt", "0"],
        {},
        "argument --lockstep-dt: '0' is out of range; expected a finite number > 0",
    ),
    # --env-kwargs
    (
        "env-kwargs-malformed-dict",
        [
            "evaluate",
            "softrigid/Finger-v0",
            "--policy",
            "zero",
            "--env-kwargs",
            "model={'link_mass': }",
        ],
        {},
        "--env-kwargs model={'link_mass': }: the value is a malformed Python literal",
    ),
    (
        "env-kwargs-malformed-list",
        ["certify", "softrigid/Finger-v0", "--env-kwargs", "model=[1, 2"],
        {},
        "--env-kwargs model=[1, 2: the value is a malformed Python literal",
    ),
    (
        "env-kwargs-no-equals",
        ["evaluate", "softrigid/Finger-v0", "--policy", "zero", "--env-kwargs", "coupling"],
        {},
        "--env-kwargs 'coupling': expected key=value",
    ),
    (
        "env-kwargs-twice",
        ["collect", "softrigid/Testbed-v0", "--env-kwargs", "coupling=linear", "coupling=distance"],
        {},
        "--env-kwargs coupling= is given twice",
    ),
    (
        "env-kwargs-unknown-to-the-env",
        ["collect", "softrigid/Testbed-v0", "--out", "k.csv", "--env-kwargs", "bogus=1"],
        {},
        "unexpected argument(s) 'bogus'",
    ),
    # outputs: checked before any work; never overwritten without --force
    (
        "evaluate-out-unwritable",
        ["evaluate", "softrigid/Finger-v0", "--policy", "zero", "--out", "/proc/softrigid-x/y"],
        {},
        "--out /proc/softrigid-x/y: cannot create files in /proc",
    ),
    (
        "evaluate-out-under-a-file",
        ["evaluate", "softrigid/Finger-v0", "--policy", "zero", "--out", "{tmp}/f.txt/run"],
        {"f.txt": "a file"},
        "f.txt is a file, not a folder",
    ),
    (
        "evaluate-out-dangling-link",  # was refused after every episode: "lnk: File exists"
        ["evaluate", "softrigid/Finger-v0", "--policy", "zero", "--out", "lnk"],
        {"lnk": SymLink("/softrigid-nonexistent")},
        "--out lnk is a symbolic link to /softrigid-nonexistent, which does not exist",
    ),
    (
        "identify-out-dangling-link",
        ["identify", "t.csv", "--out", "lnk"],
        {"t.csv": GOOD_LOG, "lnk": SymLink("/softrigid-nonexistent")},
        "--out lnk is a symbolic link to /softrigid-nonexistent, which does not exist",
    ),
    (
        "collect-out-dangling-link",
        ["collect", "softrigid/Testbed-v0", "--out", "k.csv", "--force"],
        {"k.csv": SymLink("/softrigid-nonexistent.csv")},
        "--out k.csv is a symbolic link to /softrigid-nonexistent.csv, which does not exist",
    ),
    (
        "evaluate-force-over-a-folder-of-an-output-name",  # was refused after the episodes
        ["evaluate", "softrigid/Finger-v0", "--policy", "zero", "--out", "d", "--force"],
        {"d/metrics.json/x": ""},
        "--out d: d/metrics.json is a folder, where this run writes a file of that name",
    ),
    (
        "identify-force-over-a-folder-of-an-output-name",
        ["identify", "t.csv", "--out", "d", "--force"],
        {"t.csv": GOOD_LOG, "d/identify.png/x": ""},
        "--out d: d/identify.png is a folder, where this run writes a file of that name",
    ),
    (
        "evaluate-out-is-a-file",
        ["evaluate", "softrigid/Finger-v0", "--policy", "zero", "--out", "f.txt"],
        {"f.txt": "a file"},
        "--out f.txt is a file; expected a folder",
    ),
    (
        "evaluate-out-holds-files",
        ["evaluate", "softrigid/Finger-v0", "--policy", "zero", "--out", "old"],
        {"old/metrics.json": "{}"},
        "--out old already holds 1 file(s) (metrics.json); pass --force",
    ),
    (
        "identify-out-holds-files",
        ["identify", "t.csv", "--out", "old"],
        {"t.csv": GOOD_LOG, "old/identify.json": "{}"},
        "--out old already holds 1 file(s) (identify.json); pass --force",
    ),
    (
        "identify-out-unwritable",
        ["identify", "t.csv", "--out", "/proc/softrigid-x"],
        {"t.csv": GOOD_LOG},
        "cannot create files in /proc",
    ),
    (
        "collect-out-exists",
        ["collect", "softrigid/Testbed-v0", "--out", "k.csv"],
        {"k.csv": "t,q1\n"},
        "--out k.csv: k.csv already exists; pass --force to replace it",
    ),
    (
        "collect-record-exists",
        ["collect", "softrigid/Testbed-v0", "--out", "k.csv"],
        {"k.run.yml": "format: 1\n"},
        "k.run.yml already exists; pass --force",
    ),
    (
        "collect-default-out-exists",
        ["collect", "softrigid/Testbed-v0"],
        {"trials.csv": "t,q1\n", "trials.run.yml": "format: 1\n"},
        "trials.csv and trials.run.yml already exist",
    ),
    (
        "collect-out-not-csv",
        ["collect", "softrigid/Testbed-v0", "--out", "k.txt"],
        {},
        "--out k.txt: expected a file name ending in .csv",
    ),
    (
        "collect-out-record-name",
        ["collect", "softrigid/Testbed-v0", "--out", "k.run.yml"],
        {},
        "a name ending in run.yml is reserved for run records",
    ),
    (
        "collect-out-is-a-folder",
        ["collect", "softrigid/Testbed-v0", "--out", "d.csv"],
        {"d.csv/x": ""},
        "--out d.csv is a folder; expected a file name",
    ),
    (
        "collect-out-unwritable",
        ["collect", "softrigid/Testbed-v0", "--out", "/proc/softrigid-x/k.csv"],
        {},
        "cannot create files in /proc",
    ),
    (
        "certify-out-exists",
        ["certify", "softrigid/Testbed-v0", "--samples", "10", "--out", "r.json"],
        {"r.json": "{}"},
        "--out r.json: r.json already exists; pass --force",
    ),
    (
        "certify-out-not-json",
        ["certify", "softrigid/Testbed-v0", "--samples", "10", "--out", "r.txt"],
        {},
        "expected a file name ending in .json",
    ),
    (
        "calibrate-out-exists",
        ["calibrate", "--port", "/dev/nonexistent", "--out", "c.toml"],
        {"c.toml": "x = 1\n"},
        "--out c.toml: c.toml already exists; pass --force",
    ),
    # identify: data that cannot determine the fit, and files that are not trial logs
    (
        "identify-held-only",
        ["identify", "t.csv", "--out", "id"],
        {"t.csv": HELD_ONLY},
        "add trials with link 2 free",
    ),
    (
        "identify-free-only",
        ["identify", "t.csv", "--out", "id"],
        {"t.csv": FREE_ONLY},
        "all 36 static samples are from trials with link 2 free",
    ),
    (
        "identify-one-trial",
        ["identify", "t.csv", "--out", "id"],
        {"t.csv": ONE_TRIAL},
        "come from a single trial (one set point)",
    ),
    (
        "identify-bom",
        ["identify", "t.csv"],
        {"t.csv": b"\xef\xbb\xbf" + GOOD_LOG.encode()},
        "t.csv starts with a UTF-8 byte-order mark",
    ),
    (
        "identify-binary",
        ["identify", "t.csv"],
        {"t.csv": bytes(range(256)) * 4},
        "t.csv is not a text CSV file: byte 128 (0x80) is not utf-8",
    ),
    ("identify-missing", ["identify", "nope.csv"], {}, "cannot read trial log nope.csv"),
    (
        "identify-two-tau-columns",
        ["identify", "t.csv"],
        {"t.csv": TWO_TAUS},
        "t.csv, row 1 (the header): column(s) named more than once: tau in columns 6, 9",
    ),
    (
        "identify-non-integer-trial",
        ["identify", "t.csv"],
        {"t.csv": HALF_TRIAL},
        "t.csv, row 2, column trial: expected a whole number (the trial's id), got '0.5'",
    ),
    (
        "identify-rows-repeated",  # was n doubled and every k_se shrunk by sqrt(2), no word
        ["identify", "t.csv", "--out", "id"],
        {"t.csv": GOOD_LOG + "".join(GOOD_LOG.splitlines(keepends=True)[1:])},
        "t.csv: 36 row(s) repeat another row exactly (the first: trial 0 at t = 0 s)",
    ),
    (
        "identify-underscore-in-a-number",  # was read as 1000
        ["identify", "t.csv"],
        {"t.csv": UNDERSCORE_TAU},
        "t.csv, row 2, column tau: '1_000' is not a number",
    ),
    (
        "identify-trial-id-beyond-int64",
        ["identify", "t.csv"],
        {"t.csv": _log([(0.1, 0.0, 0.03, 1, 10**21), (0.2, 0.0, 0.06, 0, 10**21 + 1)])},
        "column trial: trial id '1000000000000000000000' is beyond the ids a trial log holds",
    ),
    (
        "identify-trial-id-float-beyond-2-53",
        ["identify", "t.csv"],
        {"t.csv": _log([(0.1, 0.0, 0.03, 1, "1e17"), (0.2, 0.0, 0.06, 0, "1e17")])},
        "column trial: '1e17' is a float beyond 2**53",
    ),
    (
        "identify-unknown-model",
        ["identify", "t.csv", "--models", "hookean"],
        {"t.csv": GOOD_LOG},
        "model 'hookean' is not a coupling model",
    ),
    # collect on the hardware env: the simulation's options (issue 20, probe 2 S2: noise was
    # added to the measured angles in the log, --held-angle taken and ignored); refused before
    # the port is opened
    *(
        (
            f"collect-hardware{option}",
            ["collect", HW, option, value, "--env-kwargs", "port='/dev/softrigid-nonexistent'"],
            {},
            f"{option} {value} ({name}): {what}, is for softrigid/Testbed-v0 only; on "
            "softrigid/TestbedHardware-v0 the log holds what the sensors measured",
        )
        for option, value, name, what in (
            ("--noise-q", "0.1", "noise_q", "noise added to the simulated q1, q2"),
            ("--noise-tau", "0.05", "noise_tau", "noise added to the simulated tau"),
            ("--held-angle", "0.5", "held_angle", "where the simulator's clamp holds link 2"),
            ("--held-angle", "0.0", "held_angle", "where the simulator's clamp holds link 2"),
        )
    ),
    # evaluate: a target of 1e9 rad (probe 1 A9: exit 0, an error of 1e9) and a mass of 1e300 kg
    # (probe 1 D6: numpy overflow lines, then an equilibrium error blaming the target)
    (
        "evaluate-target-1e9-rad",
        ["evaluate", "softrigid/Finger-v0", "--policy", "pd:feedforward"]
        + ["--env-kwargs", "max_episode_steps=50", "target=(1e9,0)", "--out", "o"],
        {},
        "target=[1000000000.0, 0.0]: expected angles in [-3.142, 3.142] rad",
    ),
    (
        "evaluate-mass-1e300-kg",
        ["evaluate", "softrigid/Finger-v0", "--policy", "pd:feedforward"]
        + ["--env-kwargs", "max_episode_steps=50", "model={'link_mass': 1e300}", "--out", "o"],
        {},
        "FingerParams.link_mass=1e+300 is invalid: expected a number or a sequence of 3 numbers "
        "in kg, each > 0 and in the plausible range from 1e-06 to 1000 kg",
    ),
    (
        "collect-substeps-1e9",
        ["collect", "softrigid/Testbed-v0", "--env-kwargs", "model={'substeps': 1000000000}"],
        {},
        "TestbedParams.substeps=1000000000 is invalid: expected an integer >= 1 and in the "
        "plausible range from 1 to 10000",
    ),
    (
        "collect-dt-1e-300",
        ["collect", "softrigid/Testbed-v0", "--env-kwargs", "model={'dt': 1e-300}"],
        {},
        "TestbedParams.dt=1e-300 is invalid: expected a finite number in s > 0 and in the "
        "plausible range from 1e-05 to 1 s",
    ),
    # issue 20, fresh probe: unbounded or silently ignored
    (
        "evaluate-episodes-1e9",  # ran without end, every trajectory kept
        ["evaluate", "softrigid/Finger-v0", "--policy", "zero", "--episodes", "1000000000"],
        {},
        "argument --episodes: '1000000000' is out of range; expected an integer >= 1 and <= 10000",
    ),
    (
        "evaluate-kp-1e300",  # certify refuses a gain above 1e9; evaluate ran a bang-bang law
        ["evaluate", "softrigid/Finger-v0", "--policy", "pd:feedforward", "--kp", "1e300"],
        {},
        "argument --kp: '1e300' is out of range; expected a number >= 0 and <= 1e+09",
    ),
    (
        "evaluate-ki-1e300",
        ["evaluate", "softrigid/TestbedForce-v0", "--policy", "force-pid", "--ki", "1e300"],
        {},
        "argument --ki: '1e300' is out of range; expected a finite number >= 0 and <= 1e+09",
    ),
    (
        "evaluate-out-empty",  # was taken as no --out: runs/evaluate-Finger-v0 written
        ["evaluate", "softrigid/Finger-v0", "--policy", "zero", "--out", ""],
        {},
        "--out '': expected a file or folder name, not an empty one",
    ),
    (
        "evaluate-num-envs",  # was "RobotSpec.simulation() got multiple values for argument"
        ["evaluate", "softrigid/Finger-v0", "--policy", "zero", "--env-kwargs", "num_envs=4"],
        {},
        "num_envs=4 is for a vector env: gymnasium.make_vec(id, num_envs=N)",
    ),
    (
        "collect-trials-1e9",  # built a plan of 1e9 set points for minutes, silently
        ["collect", "softrigid/Testbed-v0", "--trials", "1000000000"],
        {},
        "argument --trials: '1000000000' is out of range; expected an integer >= 2 and <= 10000",
    ),
    (
        "collect-noise-q-1e9",  # a log of noise written as if measured
        ["collect", "softrigid/Testbed-v0", "--noise-q", "1e9"],
        {},
        "argument --noise-q: '1e9' is out of range; expected a finite number >= 0 and <= 1",
    ),
    (
        "collect-noise-tau-1e300",
        ["collect", "softrigid/Testbed-v0", "--noise-tau", "1e300"],
        {},
        "argument --noise-tau: '1e300' is out of range; expected a finite number >= 0 and <= 2",
    ),
    *(
        (
            f"collect-env-kwargs-{key}",  # ignored (each trial's target is its set point), recorded
            ["collect", "softrigid/Testbed-v0", "--env-kwargs", f"{key}={value}"],
            {},
            f"--env-kwargs {key}={value}: collect sets it itself (each trial's target is its set "
            "point (--range)); leave it out",
        )
        for key, value in (
            ("target", "0.9"),
            ("random_target", "True"),
            ("target_range", "(0.0, 1.0)"),
        )
    ),
    (
        "certify-out-empty",  # was taken as no --out: rc 1, the report printed, no file
        ["certify", "softrigid/Testbed-v0", "--samples", "100", "--out", ""],
        {},
        "--out '': expected a file or folder name, not an empty one",
    ),
    # reproduce --jobs 1e9 (probe 5, low list: accepted; 8 processes started on 2 cores)
    *(
        (
            f"reproduce-jobs-{label}",
            ["reproduce", "--quick", "--jobs", jobs, "--out", "r"],
            {},
            f"argument --jobs: {jobs!r}{problem} an integer >= 1 and <= ",
        )
        for label, jobs, problem in (
            ("1e9", "1e9", ": expected"),
            ("huge", "1000000000", " is out of range; expected"),
        )
    ),
    (
        "reproduce-jobs-names-the-bound",
        ["reproduce", "--jobs", "1000000000", "--out", "r"],
        {},
        "cores this process may use; each part runs in a process of its own)",
    ),
    # reproduce --only with no part (probe 2 M11: "--only : no part is not a part")
    *(
        (
            f"reproduce-only-{label}",
            ["reproduce", "--only", only, "--out", "r"],
            {},
            f"argument --only {only!r}: expected at least one part of finger, flipper, "
            "identification, force, disturbance, stability, hil, rl",
        )
        for label, only in (("empty", ""), ("comma", ","), ("blanks", " , "))
    ),
]


def _snapshot(root: pathlib.Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): (
            f"-> {os.readlink(p)}"
            if p.is_symlink()
            else hashlib.sha256(p.read_bytes()).hexdigest()
            if p.is_file()
            else "dir"
        )
        for p in sorted(root.rglob("*"))
    }


def _run(argv: list[str], capsys) -> tuple[int, str]:
    try:
        rc = main(argv)
    except SystemExit as exit_:  # argparse's refusals
        rc = exit_.code
    return rc, capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "files", "fragment"),
    [case[1:] for case in CASES],
    ids=[case[0] for case in CASES],
)
def test_refusal_exits_2_with_one_line_and_changes_no_file(
    tmp_path, monkeypatch, capsys, argv, files, fragment
):
    monkeypatch.chdir(tmp_path)
    for name, content in files.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, SymLink):
            path.symlink_to(content)
        elif isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
    before = _snapshot(tmp_path)
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    rc, err = _run(argv, capsys)
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"softrigid {argv[0]}: error: "), err
    assert fragment in lines[0]
    assert _snapshot(tmp_path) == before


@pytest.mark.parametrize(
    "argv",
    [
        ["evaluate", "softrigid/Nope-v0", "--policy", "zero"],
        ["certify", "softrigid/Testbed-v0", "--samples", "-5"],
        ["collect", "softrigid/Finger-v0"],
        ["evaluate", "softrigid/Finger-v0", "--policy", "force-pid"],
        # the hardware env warns of its missing calibration (a gymnasium UserWarning with its
        # source line, printed before the error) while the port is refused: one line only
        [
            "evaluate",
            HW,
            "--policy",
            "zero",
            "--env-kwargs",
            "max_episode_steps=50",
            "port='/dev/softrigid-nonexistent'",
        ],
    ],
    ids=["unknown-env", "argparse", "collect-env", "force-pid", "hardware-without-port"],
)
def test_the_console_script_refuses_without_a_traceback(tmp_path, argv):
    out = subprocess.run(["softrigid", *argv], capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_collect_on_the_hardware_env_with_stdin_closed_keeps_the_old_log(tmp_path, sdk_patience):
    """The prompt before the first trial meets a closed stdin: exit 2, the old log and record
    unchanged, no partial file left (no sample was logged)."""
    from softrigid.hardware import Emulator

    (tmp_path / "k.csv").write_text("old log\n")
    (tmp_path / "k.run.yml").write_text("format: 1\n")
    before = _snapshot(tmp_path)
    with Emulator() as emu:
        out = subprocess.run(
            ["softrigid", "collect", HW, "--trials", "2", "--out", "k.csv", "--force"]
            + ["--env-kwargs", f"port={emu.port!r}", "control_hz=0", "log=None"],
            capture_output=True,
            text=True,
            cwd=tmp_path,
            stdin=subprocess.DEVNULL,
            timeout=120,
        )
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith("softrigid collect: error: collect stopped in trial 1/2: stdin was")
    assert "k.csv was not written (the existing one is unchanged)" in last
    assert _snapshot(tmp_path) == before


# ------------------------------------------------------------------------ the functions' tables
@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"trials": 1}, "trials=1 is out of range; expected an integer >= 2"),
        ({"trials": 2.0}, "trials=2.0 is not an integer"),
        ({"trials": True}, "trials=True is not an integer"),
        ({"noise_q": math.nan}, "noise_q=nan is not finite"),
        ({"noise_tau": -1.0}, "noise_tau=-1.0 is out of range"),
        ({"angle_range": (0.5, 0.5)}, "low < high"),
        ({"angle_range": (0.0, math.inf)}, "range high=inf is not finite"),
        ({"angle_range": (1.0,)}, "expected (low, high)"),
        ({"held_angle": math.nan}, "held_angle=nan is not finite"),
        ({"held_angle": 1e9}, "held_angle=1000000000.0 is out of range; expected a finite number"),
        ({"held_angle": -4.0}, "held_angle=-4.0 is out of range"),
        ({"seed": -1}, "seed=-1 is out of range"),
        (
            {"settle_velocity": 0.0},
            "settle_velocity=0.0 is out of range; expected a finite number > 0",
        ),
        ({"max_time": math.inf}, "max_time=inf is not finite"),
        ({"K_P": 0.0}, "K_P=0.0 is out of range"),
        ({"K_D": 0.0}, "K_D=0.0 is out of range; expected a finite number > 0"),  # was refused late
        ({"angle_range": (-3.0, 1.0)}, "set points outside what link 1 can reach"),
        ({"env_kwargs": "coupling=linear"}, "expected a dict"),
        (
            {"env_kwargs": {"max_episode_steps": 5}},  # was ignored, recorded as if applied
            "max_episode_steps=5: collect runs each trial until both links are static",
        ),
        ({"out": "k.txt"}, "expected a file name ending in .csv"),
        (
            {"env_kwargs": {"bogus": 1}},
            "--env-kwargs bogus=1: TestbedEnv got unexpected argument(s) 'bogus'; accepted:",
        ),
        (
            {"env_kwargs": {"coupling": "linaer"}},
            "--env-kwargs coupling='linaer': coupling='linaer' is not a coupling model",
        ),
    ],
)
def test_collect_refuses_bad_input_before_any_work(tmp_path, kwargs, fragment):
    from softrigid.experiments.collect import collect

    kwargs = {"out": tmp_path / "k.csv", **kwargs}
    with pytest.raises(UsageError) as err:
        collect("softrigid/Testbed-v0", trials=kwargs.pop("trials", 4), progress=False, **kwargs)
    assert fragment in str(err.value)
    assert "environment creator" not in str(err.value)  # gymnasium's suffix, kwargs repeated
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("args", "kwargs", "fragment"),
    [
        (("softrigid/Nope-v0", ["zero"]), {}, "unknown env id"),
        (("softrigid/Finger-v0", []), {}, "no policy given"),
        (("softrigid/Finger-v0", ["force-pid"]), {}, "force-pid serves the force task"),
        (
            ("softrigid/Finger-v0", ["sb3:ppo"]),
            {},
            "ppo does not exist; expected a softrigid train run folder",
        ),
        (("softrigid/Finger-v0", ["zero"]), {"episodes": 0}, "episodes=0 is out of range"),
        (("softrigid/Finger-v0", ["zero"]), {"seed": 1.5}, "seed=1.5 is not an integer"),
        (("softrigid/Finger-v0", ["pd:none"]), {"gains": {"K_P": math.nan}}, "K_P=nan"),
        (("softrigid/Finger-v0", ["pd:none"]), {"gains": {"K_D": [1.0, -1.0]}}, "K_D=-1.0"),
        (
            ("softrigid/Finger-v0", ["pd:none"]),
            {"gains": {"K_P": 0.0}},
            "K_P=0.0 is out of range for pd:none; expected a number > 0",
        ),
        (
            ("softrigid/Finger-v0", ["pd:none"]),
            {"gains": {"K_P": [1.0, 2.0, 3.0]}},
            "K_P=[1.0, 2.0, 3.0] has 3 entries; softrigid/Finger-v0 has 2 actuated joints",
        ),
        (
            ("softrigid/TestbedForce-v0", ["force-pid"]),
            {"gains": {"K_I": [1.0, 2.0]}},
            "K_I=[1.0, 2.0]: force-pid takes a single number",
        ),
        (("softrigid/Finger-v0", ["zero", "zero"]), {}, "--policy zero is given twice"),
        (("softrigid/Finger-v0", ["zero"]), {"out": "/proc/softrigid-x"}, "cannot create files"),
    ],
)
def test_evaluate_refuses_bad_input_before_any_work(args, kwargs, fragment):
    from softrigid.experiments.evaluate import evaluate

    with pytest.raises(UsageError, match=None) as err:
        evaluate(*args, progress=False, **kwargs)
    assert fragment in str(err.value)


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"joint_stiffness": math.nan}, "joint_stiffness=nan is not finite"),
        ({"joint_stiffness": -0.1}, "joint_stiffness=-0.1 is out of range"),
        ({"folds": 0}, "folds=0 is out of range; expected an integer >= 2"),
        ({"folds": 2.5}, "folds=2.5 is not an integer"),
        ({"static_velocity": -1.0}, "static_velocity=-1.0 is out of range"),
        ({"link_lengths": (0.08,)}, "expected two lengths"),
        ({"link_lengths": (0.08, math.inf)}, "link length 2=inf is not finite"),
        ({"delta_max": 0.0}, "delta_max=0.0 is out of range"),
        ({"models": ["hookean"]}, "'hookean' is not a coupling model"),
    ],
)
def test_identify_refuses_bad_options_before_reading(tmp_path, kwargs, fragment):
    from softrigid.experiments.identify import identify

    path = tmp_path / "t.csv"
    path.write_text(GOOD_LOG)
    with pytest.raises(ValueError) as err:
        identify(path, out=tmp_path / "id", **kwargs)
    assert fragment in str(err.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]


@pytest.mark.parametrize(
    ("value", "kwargs", "ok", "fragment"),
    [
        (1.5, {}, 1.5, None),
        (np.float64(2.0), {"low": 0}, 2.0, None),
        (np.int64(3), {"integer": True}, 3, None),
        (math.nan, {}, None, "x=nan is not finite; expected a finite number"),
        (-math.inf, {"low": 0}, None, "x=-inf is not finite"),
        (
            0.0,
            {"low": 0, "low_open": True},
            None,
            "x=0.0 is out of range; expected a finite number > 0",
        ),
        (5, {"high": 4}, None, "x=5 is out of range; expected a finite number <= 4"),
        (True, {}, None, "x=True is not a number"),
        ("1", {}, None, "x='1' is not a number"),
        (2.0, {"integer": True}, None, "x=2.0 is not an integer"),
        (None, {}, None, "x=None is not a number"),
    ],
)
def test_check_number(value, kwargs, ok, fragment):
    if fragment is None:
        assert check_number("x", value, **kwargs) == ok
    else:
        with pytest.raises(UsageError) as err:
            check_number("x", value, **kwargs)
        assert str(err.value).startswith(fragment)


@pytest.mark.parametrize(
    ("items", "expected", "fragment"),
    [
        (
            ["coupling=neo_hookean", "random_target=True"],
            {"coupling": "neo_hookean", "random_target": True},
            None,
        ),
        (["model={'link_mass': 0.2}"], {"model": {"link_mass": 0.2}}, None),
        (["model=fitted.toml"], {"model": "fitted.toml"}, None),  # a path stays a path
        (["port=/dev/ttyUSB0", "x=1e-3"], {"port": "/dev/ttyUSB0", "x": 1e-3}, None),
        (None, {}, None),
        (["model={'link_mass': }"], None, "malformed Python literal"),
        (["model={'link_mass': 0.2"], None, "malformed Python literal"),
        (["target=(0.1,"], None, "malformed Python literal"),
        (["log='runs/x"], None, "malformed Python literal"),
        (["=1"], None, "expected key=value"),
        (["1x=2"], None, "expected key=value"),
        (["a=1", "a=2"], None, "a= is given twice"),
    ],
)
def test_parse_env_kwargs(items, expected, fragment):
    if fragment is None:
        assert parse_env_kwargs(items) == expected
    else:
        with pytest.raises(UsageError, match=None) as err:
            parse_env_kwargs(items)
        assert fragment in str(err.value)


def test_env_id_and_policy_checks():
    assert check_env_id(HW) == HW
    assert check_env_id("softrigid/Testbed-v0", serves=["softrigid/Testbed-v0"])
    with pytest.raises(UsageError, match="unknown env id 3"):
        check_env_id(3)
    with pytest.raises(UsageError, match="did you mean softrigid/Finger-v0"):
        check_env_id("softrigid/Fingr-v0")
    check_policy_for_env("force-pid", "softrigid/TestbedForce-v0")
    check_policy_for_env("force-pid", HW, {"task": "force"})
    check_policy_for_env("pd:feedback", HW)
    with pytest.raises(UsageError, match="is the force task"):
        check_policy_for_env("pd:feedback", HW, {"task": "force"})


def test_output_checks(tmp_path):
    # a file: refused when it or its run record exists, unless force
    out = tmp_path / "k.csv"
    assert check_output_file(out) == out
    out.write_text("x")
    with pytest.raises(UsageError, match="already exists; pass --force"):
        check_output_file(out)
    assert check_output_file(out, force=True) == out
    out.unlink()
    (tmp_path / "k.run.yml").write_text("x")
    with pytest.raises(UsageError, match="k.run.yml already exists"):
        check_output_file(out)
    assert check_output_file(out, record=False) == out
    with pytest.raises(UsageError, match="with a suffix"):
        check_output_file(tmp_path / "noext")
    # a folder: new, empty, or any with force; a default one is numbered instead
    folder = tmp_path / "runs" / "x"
    assert check_output_dir(folder) == folder and not folder.exists()  # nothing created
    folder.mkdir(parents=True)
    assert check_output_dir(folder) == folder  # empty: nothing to lose
    (folder / "metrics.json").write_text("{}")
    with pytest.raises(UsageError, match="already holds 1 file"):
        check_output_dir(folder)
    assert check_output_dir(folder, force=True) == folder
    assert check_output_dir(folder, numbered=True) == tmp_path / "runs" / "x-2"
    (tmp_path / "runs" / "x-2").mkdir()
    (tmp_path / "runs" / "x-2" / "a").write_text("")
    assert next_free_dir(folder) == tmp_path / "runs" / "x-3"
    if os.geteuid() != 0:  # root writes anywhere; /proc refuses everyone (the table above)
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o555)
        with pytest.raises(UsageError, match="cannot"):
            check_output_dir(locked / "sub")
    assert not any(p.name.startswith(".softrigid-probe") for p in tmp_path.rglob("*"))


def test_module_entry_point_refuses_like_the_script(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "softrigid.experiments", "collect", "softrigid/Finger-v0"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert out.returncode == 2 and "collect does not serve softrigid/Finger-v0" in out.stderr


# ------------------------------------------------------------------------------- a full disk
@pytest.fixture
def small_disk(tmp_path):
    """A real filesystem of 512 KiB (a tmpfs) to fill; skipped where it cannot be mounted (not
    root, no mount(8), a container that refuses it)."""
    import shutil

    disk = tmp_path / "disk"
    disk.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a small tmpfs needs root and mount(8)")
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=512k", "tmpfs", str(disk)],
        capture_output=True,
        text=True,
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
    try:
        yield disk
    finally:
        subprocess.run(["umount", str(disk)], check=False)


def _fill(disk: pathlib.Path, leave: int) -> None:
    """Fill ``disk`` with one file, leaving ``leave`` bytes free."""
    st = os.statvfs(disk)
    (disk / "filler").write_bytes(b"\0" * (st.f_bavail * st.f_frsize - leave))
    assert os.statvfs(disk).f_bavail * st.f_frsize == leave


EVALUATE = ["evaluate", "softrigid/Finger-v0", "--policy", "zero"]
EVALUATE += ["--env-kwargs", "max_episode_steps=20", "--out", "{disk}/run"]
COLLECT = ["collect", "softrigid/Testbed-v0", "--trials", "6", "--out", "{disk}/run/k.csv"]


@pytest.mark.parametrize(
    ("argv", "leave", "fragment"),
    [
        (EVALUATE, 8192, "No space left on device while writing the plots"),
        (EVALUATE, 0, "No space left on device while writing metrics.json; nothing was kept"),
        (["identify", "{tmp}/t.csv", "--out", "{disk}/run"], 8192, "No space left on device"),
        (["identify", "{tmp}/t.csv", "--out", "{disk}/run"], 0, "nothing was kept"),
        (COLLECT, 12288, "No space left on device"),
        (COLLECT, 0, "no sample was logged and nothing was written"),
    ],
    ids=["evaluate", "evaluate-nothing", "identify", "identify-nothing", "collect", "collect-none"],
)
def test_a_full_disk_says_what_is_complete_and_leaves_nothing_empty(
    small_disk, tmp_path, capsys, argv, leave, fragment
):
    """On a full disk: exit 2 with one line that names the files that are complete (kept, whole)
    and what was not written; no file that holds nothing (a 0-byte or temporary file) is left,
    and no run record pretends the run finished."""
    import json

    from softrigid.hardware.trial_log import load_trials

    (tmp_path / "t.csv").write_text(GOOD_LOG)
    _fill(small_disk, leave)
    argv = [a.format(disk=small_disk, tmp=tmp_path) for a in argv]
    rc, err = _run(argv, capsys)
    assert rc == 2, err
    lines = [line for line in err.splitlines() if line.startswith("softrigid ")]  # no bar
    assert len(lines) == 1 and fragment in lines[0], err
    assert lines[0].startswith(f"softrigid {argv[0]}: error: ") and "Traceback" not in err
    left = sorted(p for p in small_disk.rglob("*") if p.is_file() and p.name != "filler")
    assert all(p.stat().st_size > 0 and ".tmp" not in p.name for p in left), left
    names = [p.name for p in left]
    if argv[0] == "collect":
        assert "k.csv" not in names and "k.run.yml" not in names  # the log was not finished
        if left:
            partial = small_disk / "run" / next(n for n in names if n.endswith(".csv"))
            assert f"samples logged so far are kept, whole rows, in {partial}" in lines[0]
            samples = int(lines[0].split(" samples logged so far")[0].rsplit(" ", 1)[1])
            assert len(load_trials(partial)) == samples > 0  # every row whole, none torn
        else:
            assert not (small_disk / "run").exists()  # the folder it made, removed again
        return
    assert "run.yml" not in names  # a folder without run.yml: the run did not finish
    if not left:
        assert not (small_disk / "run").exists()
        return
    kept = lines[0].split("complete and kept: ")[1].split("; not written: ")[0].split(", ")
    assert sorted(kept) == sorted(names)  # the message names exactly what is there
    assert "run.yml" in lines[0].split("; not written: ")[1]
    for p in left:
        if p.suffix == ".json":
            json.loads(p.read_text())  # whole


def test_a_full_disk_in_a_folder_of_an_earlier_run_leaves_no_record_of_that_run(small_disk, capsys):
    """--force into the folder of a finished run, and the disk fills: the new metrics.json is
    there, so the old run.yml (which would describe it as the earlier run's) is gone too."""
    argv = [a.format(disk=small_disk) for a in EVALUATE]
    assert _run(argv, capsys)[0] == 0
    assert (small_disk / "run" / "run.yml").is_file()
    _fill(small_disk, 4096)
    rc, err = _run([*argv, "--episodes", "2", "--force"], capsys)
    assert rc == 2 and "the earlier run's run.yml was removed" in err, err
    assert not (small_disk / "run" / "run.yml").exists()


# ------------------------------------------------------------------ a compile is not a hang
def _compile_note(monkeypatch, capsys, argv, module, name, dtype):
    """Run ``argv`` with ``softrigid.<module>.<name>`` replaced by work that compiles a new
    dispatcher of a kernel twice; return the note's line and the work's error line."""
    import importlib

    from numba import njit
    from softrigid.envs import _kernels

    # a new dispatcher of a kernel, no disk cache: it compiles, whatever this process ran before
    size = njit(cache=False, error_model="numpy")(_kernels._size.py_func)
    dims = iter(range(3, 9))

    def work(*args, **kwargs):
        n = next(dims)
        size(np.empty((0,) * n), np.zeros(2, dtype))
        size(np.empty((0,) * next(dims)), np.zeros(2, dtype))  # said once only
        raise UsageError(f"stopped after a compile of a {n}-link tree")

    monkeypatch.setattr(importlib.import_module(f"softrigid.{module}"), name, work)
    rc, err = _run(argv, capsys)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 2, err
    n = lines[1].split("compile of a ")[1].split("-link")[0]
    assert lines[0] == (
        f"softrigid {argv[0]}: note: compiling the kernels for a {n}-link tree (15-30 s on an idle "
        "machine, minutes under load; once: numba caches them)"
    )


@pytest.mark.parametrize(
    ("argv", "target", "dtype"),
    [
        (["evaluate", "softrigid/Finger-v0", "--policy", "zero"], "evaluate.evaluate", np.uint16),
        (["collect", "softrigid/Testbed-v0", "--out", "k.csv"], "collect.collect", np.uint32),
    ],
    ids=["evaluate", "collect"],
)
def test_a_kernel_compile_is_said_once_on_stderr(
    tmp_path, monkeypatch, capsys, argv, target, dtype
):
    """Issue 20 (probe 1 C2): a specialization numba had to compile took 99 s without a word;
    the commands now say so once, at once, with the tree size."""
    monkeypatch.chdir(tmp_path)
    module, name = target.split(".")
    _compile_note(monkeypatch, capsys, argv, f"experiments.{module}", name, dtype)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("only", ["", ",", " , ", []], ids=["empty", "comma", "blanks", "list"])
def test_reproduce_from_python_says_the_commands_words_for_an_empty_only(tmp_path, only):
    """Issue 20, fresh probe: a library caller got "no part is not a part" for an empty only."""
    from softrigid.experiments.reproduce import reproduce

    with pytest.raises(UsageError, match=r"expected at least one part of finger, flipper, ") as e:
        reproduce(tmp_path / "r", only=only, progress=False)
    assert "is not a part" not in str(e.value)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(UsageError, match=r"'nope' is not a part; choose from: finger"):
        reproduce(tmp_path / "r", only="finger,nope", progress=False)


@pytest.mark.parametrize(
    ("argv", "target", "dtype"),  # a dtype each: a signature not compiled before in this process
    [
        (
            ["certify", "softrigid/Testbed-v0", "--samples", "10"],
            "controllers.stability.certify",
            np.int16,
        ),
        (
            ["train", "--timesteps", "2048", "--out", "r"],
            "controllers.sb3_agent.algorithm_class",
            np.int32,
        ),
        (["sweep", "s.yml"], "experiments.commands.sweep.run_sweep", np.float32),
        (["reproduce", "--out", "r"], "experiments.commands.reproduce.reproduce", np.uint8),
    ],
    ids=["certify", "train", "sweep", "reproduce"],
)
def test_every_command_that_steps_envs_says_a_kernel_compile_once(
    tmp_path, monkeypatch, capsys, argv, target, dtype
):
    """Issue 20, fresh probe: evaluate and collect said a kernel compile, train, certify, sweep
    and reproduce stayed silent through it; ``main`` says it for them, once, and stops after."""
    monkeypatch.chdir(tmp_path)
    module, name = target.rsplit(".", 1)
    _compile_note(monkeypatch, capsys, argv, module, name, dtype)


def test_main_stops_the_compile_note_after_the_command_and_lists_without_one(monkeypatch, capsys):
    """The note is installed for the run of a command that steps envs and removed after it (a
    program calling ``main`` twice gets no listener left behind); ``list`` steps none."""
    from softrigid.envs import dispatch

    calls = []

    def announce(write):
        calls.append("start")
        return lambda: calls.append("stop")

    monkeypatch.setattr(dispatch, "announce_compiles", announce)
    rc, _ = _run(["certify", "Nope-v0"], capsys)
    assert rc == 2 and calls == ["start", "stop"]
    calls.clear()
    assert _run(["list"], capsys)[0] == 0 and calls == []


# ------------------------------------------- reproduce --jobs: 4 x the cores, a note above them


@pytest.mark.parametrize(
    ("cores", "jobs", "fragment"),
    [
        (
            1,
            "5",
            "argument --jobs: '5' is out of range; expected an integer >= 1 and <= 4 (4 x the 1",
        ),
        (2, "9", "expected an integer >= 1 and <= 8 (4 x the 2 cores this process may use;"),
        (2, "1e9", "argument --jobs: '1e9': expected an integer >= 1 and <= 8"),
    ],
)
def test_jobs_beyond_four_per_core_are_refused_naming_the_cores(
    tmp_path, monkeypatch, capsys, cores, jobs, fragment
):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(reproduce_command, "default_jobs", lambda: cores)
    with pytest.raises(SystemExit) as exit_:
        main(["reproduce", "--jobs", jobs, "--out", "r"])
    assert exit_.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], lines
    assert list(tmp_path.iterdir()) == []


def test_reproduce_from_python_bounds_jobs_as_the_command_does(tmp_path, monkeypatch):
    """The library call takes the command's bound (it accepted jobs=1e9), writing nothing."""
    from softrigid.experiments.reproduce import reproduce, runner

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(runner, "available_cores", lambda: 2)
    with pytest.raises(UsageError, match=r"jobs=1000000000 is out of range; .* <= 8"):
        reproduce(jobs=10**9, only=["finger"], quick=True, out=tmp_path / "r")
    assert list(tmp_path.iterdir()) == []


def test_jobs_above_the_cores_run_with_a_note(tmp_path, monkeypatch, capsys):
    """Probe 5 (low): --jobs 1e9 started one process per part on 2 cores without a word."""
    monkeypatch.setattr(reproduce_command, "default_jobs", lambda: 1)
    rc = main(
        [
            "reproduce",
            "--quick",
            "--only",
            "disturbance,stability",
            "--jobs",
            "3",
            "--out",
            str(tmp_path / "r"),
        ]
    )
    assert rc in (0, 1)
    err = capsys.readouterr().err
    assert (
        "softrigid reproduce: --jobs 3 is more than the 1 cores this process may use: up to 2 "
        "parts run at once and share them (each runs slower)"
    ) in err
    assert (tmp_path / "r" / "summary.md").exists()


def test_no_note_when_the_parts_fit_the_cores(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(reproduce_command, "default_jobs", lambda: 1)
    main(["reproduce", "--quick", "--only", "disturbance", "--jobs", "3", "--out", str(tmp_path)])
    assert "more than the 1 cores" not in capsys.readouterr().err
