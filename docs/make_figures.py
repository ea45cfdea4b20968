"""Regenerate the figures of the docs and the README: ``python docs/make_figures.py`` (writes
docs/img/*.png; the README's ``reproduce-*.png`` are copies of a full ``softrigid reproduce`` run's)."""

from __future__ import annotations

import pathlib
import shutil
import tempfile

import softrigid.envs as se
from softrigid.experiments.evaluate import EvaluationJob, evaluate

IMG = pathlib.Path(__file__).parent / "img"


def _run(name: str, env_id: str, specs: list[str], files: list[str], **fields) -> None:
    """``evaluate`` of the job ``EvaluationJob(env_id, specs, **fields)`` into a temporary folder;
    its ``files`` copied to ``docs/img/<name>-<file>``."""
    job = EvaluationJob(env_id, specs, **fields)
    with tempfile.TemporaryDirectory() as tmp:
        evaluate(job, out=tmp, progress=False)
        for f in files:
            shutil.copy(pathlib.Path(tmp) / f, IMG / f"{name}-{f}")


# the README's figures: (part, file in the part's folder)
REPRODUCE_FIGURES = [
    ("finger", "finger.png"),
    ("flipper", "flipper-snapshots.png"),
    ("flipper", "flipper-grid.png"),
    ("identification", "identify/identify.png"),
    ("force", "force.png"),
    ("disturbance", "disturbance.png"),
]


def _reproduce_figures() -> None:
    from softrigid.experiments.reproduce import reproduce

    parts = sorted({part for part, _ in REPRODUCE_FIGURES})
    with tempfile.TemporaryDirectory() as tmp:
        out = pathlib.Path(tmp) / "reproduce"
        reproduce(out, only=parts, progress=False)
        for part, name in REPRODUCE_FIGURES:
            shutil.copy(out / part / name, IMG / f"reproduce-{pathlib.Path(name).name}")


def main() -> None:
    IMG.mkdir(exist_ok=True)
    _reproduce_figures()
    _run(
        "finger",
        "softrigid/Finger-v0",
        ["pd:feedforward", "pd:none"],
        ["trajectories.png", "torques.png"],
    )
    pulse = [se.Pulse(joint=1, start=3.0, duration=3.0, torque=0.05)]
    _run(
        "testbed-disturbance",
        "softrigid/Testbed-v0",
        ["pd:feedforward", "pd:feedback", "pd:none"],
        ["trajectories.png"],
        env_kwargs={"disturbance": pulse},
    )
    _run(
        "flipper-track",
        "softrigid/Flipper-v0",
        ["pd:feedback", "pd:feedforward", "pd:none"],
        ["trajectories.png"],
        env_kwargs={"task": "track"},
    )
    _run(
        "force",
        "softrigid/TestbedForce-v0",
        ["force-pid"],
        ["force.png"],
        env_kwargs={"coupling": "neo_hookean"},
    )


if __name__ == "__main__":
    main()
