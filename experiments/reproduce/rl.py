"""The ``rl`` part of ``softrigid reproduce``: the committed agents under ``experiments/agents/`` beside
the controllers of their task; skipped, with the reason, when there is none or no stable-baselines3.
See ``docs/reproduce.md``."""

from __future__ import annotations

import importlib.util
import pathlib
from typing import Any

from ..checks import atomic_write_text
from .common import Progress, write_json
from .settings import (
    AGENTS_DIR,
    Settings,
)


def agent_folders(root: pathlib.Path | None = None) -> list[pathlib.Path]:
    """The run folders under ``root`` (default :data:`AGENTS_DIR`) that hold a trained model."""
    root = AGENTS_DIR if root is None else root
    if not root.is_dir():
        return []
    return sorted(
        p
        for p in root.iterdir()
        if p.is_dir()
        and (p / "config.yml").is_file()
        and ((p / "model.zip").is_file() or (p / "best_model.zip").is_file())
    )


def part_rl(out: pathlib.Path, s: Settings, bar: Progress) -> dict[str, Any]:
    """The committed agents (``experiments/agents/<name>/``, ``softrigid train`` run folders) on
    the seed's episode beside the controllers; skipped when there is none or no SB3."""
    folders = agent_folders()
    if not folders:
        reason = "skipped: no committed agent under experiments/agents/<name>/ yet"
    elif importlib.util.find_spec("stable_baselines3") is None:
        reason = "skipped: stable-baselines3 is not installed (pip install -e '.[rl]')"
    else:
        reason = None
    if reason is not None:
        atomic_write_text(out / "rl.txt", reason + "\n")
        bar.update("skipped")
        return {"skipped": reason, "agents": {}}
    agents: dict[str, Any] = {}
    failed: dict[str, str] = {}
    for folder in folders:
        try:
            agents[folder.name] = _agent_beside_controllers(folder, s.seed)
        except Exception as err:  # the others still run; the part fails at the end
            failed[folder.name] = f"{type(err).__name__}: {err}"
        bar.update(folder.name)
    write_json(out / "rl.json", {"agents": agents, "failed": failed})
    if failed:
        raise RuntimeError(
            "agents that could not be evaluated: "
            + "; ".join(f"{name}: {error}" for name, error in failed.items())
        )
    return {"skipped": None, "agents": agents}


def _agent_beside_controllers(folder: pathlib.Path, seed: int) -> dict[str, Any]:
    """One agent (a ``softrigid train`` run folder, ``evaluate``'s ``sb3:PATH``, its residual base
    restored) on the episode of ``seed`` of its env without the training randomization, beside the
    controllers of that task."""
    import yaml

    from ..checks import is_force_task
    from ..evaluate import evaluate

    config = yaml.safe_load((folder / "config.yml").read_text(encoding="utf-8"))
    env_id = config["env_id"]
    env_kwargs = {
        k: v
        for k, v in ((config.get("resolved") or {}).get("env_kwargs") or {}).items()
        if k not in ("random_start", "random_target")
    }
    agent = f"sb3:{folder}"
    controllers = (
        ["force-pid"] if is_force_task(env_id, env_kwargs) else ["pd:feedforward", "pd:none"]
    )
    metrics, _ = evaluate(
        env_id, [agent, *controllers], seed=seed, env_kwargs=env_kwargs, progress=False
    )
    return {
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "algo": config.get("algo"),
        "metrics": {(f"agent:{folder.name}" if k == agent else k): v for k, v in metrics.items()},
    }
