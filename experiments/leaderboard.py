"""The leaderboard: every controller and committed agent ranked on the same seeded episodes and
conditions, with named metrics (double_pendulum's benchmark habit), as ``leaderboard.json`` and a
Markdown table. Agents count over their training seeds (rliable's IQM and 95 % interval,
:mod:`~softrigid.experiments.rl_eval`). docs/rl.md, "The leaderboard".

    python docs/make_rl_tables.py --leaderboard docs/   # docs/leaderboard.json, docs/leaderboard.md

For another program (``softrigid reproduce``'s rl part): :func:`read_leaderboard` returns the
JSON as written; ``board["entries"]`` is a list ranked by nominal return, each with
``results[condition][metric] = {"iqm", "low", "high"}`` and ``rank[condition]``.
"""

from __future__ import annotations

import json
import math
import pathlib
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .rl_eval import METRICS, episode_scores, iqm_interval

__all__ = [
    "FORMAT",
    "Condition",
    "Entry",
    "CONDITIONS",
    "agent_groups",
    "default_entries",
    "build_leaderboard",
    "merge_leaderboards",
    "write_leaderboard",
    "read_leaderboard",
    "format_leaderboard",
]

FORMAT = 1
ROOT = pathlib.Path(__file__).resolve().parent
AGENTS = ROOT / "agents"


@dataclass(frozen=True)
class Condition:
    """A test condition: the env's kwargs, and the coupling law the controllers' model assumes
    (None: the plant's own)."""

    name: str
    description: str
    env_kwargs: Mapping[str, Any]
    controller_coupling: str | None = None


def _pulse() -> list[Any]:
    from softrigid.envs import Pulse

    return [Pulse(joint=2, start=5.0, duration=0.5, torque=0.5)]


#: The Finger-v0 conditions: random targets in each; mismatch as the paper's hardware had it
#: (plant neo-Hookean, the controllers' model linear; agents trained on the linear plant).
CONDITIONS = (
    Condition("nominal", "random targets", {"random_target": True}),
    Condition(
        "mismatch",
        "plant neo-Hookean, controllers' model linear",
        {"random_target": True, "coupling": "neo_hookean"},
        "linear",
    ),
    Condition(
        "disturbance",
        "a 0.5 N m pulse on q3 at 5-5.5 s",
        {"random_target": True, "disturbance": "pulse"},
    ),
)


@dataclass
class Entry:
    """One row: a controller spec (``pd:none``) or an agent over its run folders (one per
    training seed)."""

    name: str
    kind: str  # "controller" or "agent"
    spec: str = ""
    runs: list[pathlib.Path] = field(default_factory=list)

    def policy(self, condition: Condition, run: pathlib.Path | None = None) -> Callable:
        from softrigid.controllers import CollocatedPD
        from softrigid.experiments.evaluate import load_agent, make_policy

        if self.kind == "agent":
            return lambda env: load_agent(f"sb3:{run}", env)
        if self.spec.startswith("pd:") and condition.controller_coupling is not None:
            comp = self.spec[3:]
            return lambda env: CollocatedPD.for_env(
                env, compensation=comp, coupling=condition.controller_coupling
            )
        return lambda env: make_policy(self.spec, env, None)


def _label(config: Mapping[str, Any]) -> str:
    """A short name of an agent's configuration from its ``config.yml``."""
    algo = str(config.get("algo", "?")).upper()
    wrappers = {str(n): dict(k or {}) for n, k in config["resolved"].get("env_wrapper", [])}
    parts = []
    residual = wrappers.get("softrigid.experiments.rl_wrappers.ResidualAction")
    name = algo if residual is None else f"residual {algo} on {residual.get('base')}"
    if residual is not None and residual.get("scale") is not None:
        name += f" (+-{residual['scale']:g} N m)"
    seen = wrappers.get("softrigid.experiments.rl_wrappers.AgentObservation")
    if seen:
        parts.append("obs " + "+".join(seen.get("kinds", [])))
    shaped = wrappers.get("softrigid.experiments.rl_wrappers.ErrorReward")
    if shaped:
        parts.append(f"L1 reward {shaped['weight']:g}")
    return name + (f", {', '.join(parts)}" if parts else "")


def agent_groups(root: pathlib.Path = AGENTS, env_id: str = "softrigid/Finger-v0") -> list[Entry]:
    """The committed agents of ``env_id`` under ``root`` in rl-baselines3-zoo's layout
    (``ALGO/ENV_N``), grouped by configuration (runs that differ only by seed form one entry)."""
    import yaml

    env_name = env_id.replace("/", "-")
    groups: dict[str, Entry] = {}
    for run in sorted(root.glob(f"*/{env_name}_*")):
        config_file = run / "config.yml"
        if not config_file.is_file():
            continue
        config = yaml.safe_load(config_file.read_text(encoding="utf-8"))
        label = _label(config)
        groups.setdefault(label, Entry(label, "agent")).runs.append(run)
    return list(groups.values())


def default_entries(env_id: str = "softrigid/Finger-v0") -> list[Entry]:
    """The controllers of the paper (and the coupling-unaware PD, zero) and every committed agent
    of ``env_id``: the zoo-layout groups and the earlier single-seed folders."""
    entries = [
        Entry(spec, "controller", spec=spec)
        for spec in ("pd:feedforward", "pd:feedback", "pd:no_kau", "pd:none", "zero")
    ]
    entries += agent_groups(env_id=env_id)
    for name in ("finger-ppo", "finger-residual-ppo"):
        if (AGENTS / name).is_dir() and env_id == "softrigid/Finger-v0":
            entries.append(Entry(f"{name} (seed 0, earlier)", "agent", runs=[AGENTS / name]))
    return entries


def build_leaderboard(
    entries: Sequence[Entry] | None = None,
    *,
    env_id: str = "softrigid/Finger-v0",
    conditions: Sequence[Condition] = CONDITIONS,
    episodes: int = 20,
    seed: int = 0,
    reps: int = 1000,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Evaluate every entry in every condition on episodes ``seed .. seed + episodes - 1`` and
    rank them; the dictionary :func:`write_leaderboard` writes (module docstring)."""
    entries = list(default_entries(env_id) if entries is None else entries)
    t0 = time.perf_counter()
    rows = []
    for entry in entries:
        results: dict[str, Any] = {}
        for cond in conditions:
            kwargs = dict(cond.env_kwargs)
            if kwargs.get("disturbance") == "pulse":
                kwargs["disturbance"] = _pulse()
            runs = entry.runs if entry.kind == "agent" else [None]
            per_run = [
                episode_scores(
                    env_id,
                    entry.policy(cond, run),
                    episodes=episodes,
                    seed=seed,
                    env_kwargs=kwargs,
                )
                for run in runs
            ]
            results[cond.name] = {}
            for key in METRICS:
                scores = np.array([r[key] for r in per_run])
                point, low, high = iqm_interval(scores, reps=reps)
                results[cond.name][key] = {"iqm": point, "low": low, "high": high}
            if progress is not None:
                progress(f"{entry.name} / {cond.name}: return {results[cond.name]['return']}")
        rows.append(
            {
                "name": entry.name,
                "kind": entry.kind,
                "spec": entry.spec or None,
                "runs": [_relative(r) for r in entry.runs],
                "results": results,
            }
        )
    _rank(rows, [c.name for c in conditions])
    return {
        "format": FORMAT,
        "env_id": env_id,
        "episodes": episodes,
        "seeds": [seed, seed + episodes - 1],
        "conditions": [
            {
                "name": c.name,
                "description": c.description,
                "env_kwargs": {k: str(v) for k, v in c.env_kwargs.items()},
                "controller_coupling": c.controller_coupling,
            }
            for c in conditions
        ],
        "metrics": {k: {"label": v[0], "higher_is_better": v[1]} for k, v in METRICS.items()},
        "statistic": "IQM over runs x episodes (rliable), 95% stratified-bootstrap interval over "
        "runs; a controller is one run",
        "ranked_by": "return IQM, per condition",
        "entries": rows,
        "wall_time_s": round(time.perf_counter() - t0, 1),
    }


def _rank(rows: list[dict[str, Any]], conditions: Sequence[str]) -> None:
    for cond in conditions:
        order = sorted(rows, key=lambda r: -r["results"][cond]["return"]["iqm"])
        for i, r in enumerate(order):
            r.setdefault("rank", {})[cond] = i + 1
    rows.sort(key=lambda r: r["rank"][conditions[0]])


def merge_leaderboards(*boards: Mapping[str, Any]) -> dict[str, Any]:
    """One leaderboard from boards built on the same env, episodes and conditions (entries
    evaluated at different times), ranked again; refused when they differ."""
    first = dict(boards[0])
    for b in boards[1:]:
        for key in ("env_id", "episodes", "seeds", "conditions"):
            if b[key] != first[key]:
                raise ValueError(f"cannot merge leaderboards with different {key}")
    rows = [dict(r) for b in boards for r in b["entries"]]
    for r in rows:
        r["rank"] = {}
    _rank(rows, [c["name"] for c in first["conditions"]])
    first["entries"] = rows
    first["wall_time_s"] = round(sum(b["wall_time_s"] for b in boards), 1)
    return first


def _relative(path: pathlib.Path) -> str:
    try:
        return str(pathlib.Path(path).resolve().relative_to(ROOT.parent))
    except ValueError:
        return str(path)


def _json_number(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, dict):
        return {k: _json_number(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_json_number(v) for v in x]
    return x


def write_leaderboard(board: Mapping[str, Any], folder: str | pathlib.Path) -> list[pathlib.Path]:
    """``folder/leaderboard.json`` (infinities as ``"inf"``) and ``folder/leaderboard.md``."""
    folder = pathlib.Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    js = folder / "leaderboard.json"
    js.write_text(json.dumps(_json_number(dict(board)), indent=1) + "\n")
    md = folder / "leaderboard.md"
    md.write_text(format_leaderboard(board) + "\n")
    return [js, md]


def read_leaderboard(path: str | pathlib.Path) -> dict[str, Any]:
    """A leaderboard written by :func:`write_leaderboard` (a folder or the ``.json``), with
    ``"inf"`` read back as infinity; refused when its format is not :data:`FORMAT`."""
    p = pathlib.Path(path)
    if p.is_dir():
        p = p / "leaderboard.json"
    board = json.loads(p.read_text(encoding="utf-8"), parse_constant=float)

    def back(x: Any) -> Any:
        if x in ("inf", "-inf"):
            return float(x)
        if isinstance(x, dict):
            return {k: back(v) for k, v in x.items()}
        if isinstance(x, list):
            return [back(v) for v in x]
        return x

    board = back(board)
    if board.get("format") != FORMAT:
        raise ValueError(f"{p}: leaderboard format {board.get('format')!r}; expected {FORMAT}")
    return board


def _cell(r: Mapping[str, Any]) -> str:
    point, low, high = r["iqm"], r["low"], r["high"]
    if point is None or (isinstance(point, float) and math.isinf(point)):
        return "never"
    text = f"{point:.3g}"
    finite = all(isinstance(v, (int, float)) and math.isfinite(v) for v in (low, high))
    if finite and low != high:
        text += f" [{low:.3g}, {high:.3g}]"
    return text


def format_leaderboard(board: Mapping[str, Any]) -> str:
    """One Markdown table: each entry's rank and metrics in the first condition, and its
    steady-state error and return in the others."""
    conds = [c["name"] for c in board["conditions"]]
    first = conds[0]
    head = ["#", "entry", "runs"]
    head += [f"{first}: {board['metrics'][k]['label']}" for k in board["metrics"]]
    for c in conds[1:]:
        head += [f"{c}: steady-state error (rad)", f"{c}: return"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in board["entries"]:
        cells = [str(e["rank"][first]), e["name"], str(max(1, len(e["runs"])))]
        cells += [_cell(e["results"][first][k]) for k in board["metrics"]]
        for c in conds[1:]:
            cells += [
                _cell(e["results"][c]["steady_state_error"]),
                _cell(e["results"][c]["return"]),
            ]
        lines.append("| " + " | ".join(cells) + " |")
    notes = "; ".join(f"{c['name']}: {c['description']}" for c in board["conditions"])
    lines.append("")
    lines.append(
        f"{board['env_id']}, {board['episodes']} episodes (seeds {board['seeds'][0]}.."
        f"{board['seeds'][1]}) per run and condition; {board['statistic']}; ranked by "
        f"{board['ranked_by']}. Conditions: {notes}."
    )
    return "\n".join(lines)
