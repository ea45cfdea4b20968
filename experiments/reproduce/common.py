"""What the parts of ``softrigid reproduce`` share: a part's progress bar, the headless pyplot,
saving a figure or a JSON file, and an episode's metrics on its env. See ``docs/reproduce.md``."""

from __future__ import annotations

import json
import pathlib
from typing import TYPE_CHECKING, Any

from numpy.typing import NDArray

from ..checks import atomic_write_text
from ..run_record import json_safe

if TYPE_CHECKING:
    from ..evaluate import EvaluationJob


class Progress:
    """One part's progress bar (tqdm on stderr; off when not a terminal or not wanted)."""

    def __init__(self, name: str, total: int, position: int | None, enabled: bool) -> None:
        self._bar = None
        if enabled:
            from tqdm import tqdm

            self._bar = tqdm(
                total=total, desc=f"{name:14s}", position=position, leave=True, disable=None
            )

    def update(self, what: str) -> None:
        if self._bar is not None:
            self._bar.set_postfix_str(what, refresh=False)
            self._bar.update(1)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def evaluated(job: EvaluationJob, bar: Progress, step: str = "evaluate") -> tuple[Any, Any]:
    """``evaluate(job)`` (an ``EvaluationJob``, a part's ``*_settings``) without its own progress
    bar, then ``step`` on the part's ``bar``: ``(metrics, trajectories)``."""
    from ..evaluate import evaluate

    metrics, trajs = evaluate(job, progress=False)
    bar.update(step)
    return metrics, trajs


def pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, path: pathlib.Path) -> pathlib.Path:
    fig.savefig(path, dpi=110)
    pyplot().close(fig)
    return path


def write_json(path: pathlib.Path, data: Any) -> pathlib.Path:
    atomic_write_text(path, json.dumps(json_safe(data), indent=2) + "\n")
    return path


def layout_of(env: Any) -> Any:
    from softrigid.controllers import ObservationLayout

    return ObservationLayout.from_env(env)


def episode_metrics_of(env: Any, traj: Any) -> dict[str, Any]:
    """``evaluate.episode_metrics`` of one episode on ``env``."""
    from ..evaluate import episode_metrics

    layout = layout_of(env)
    return episode_metrics(traj, layout.actuated, layout.task, layout.dt)


def window(t: NDArray, e: NDArray, start: float, stop: float) -> NDArray:
    return e[(t >= start - 1e-9) & (t < stop - 1e-9)]
