"""The leaderboard: every controller and committed agent ranked on the same seeded episodes and
conditions, with named metrics (double_pendulum's benchmark habit), one board per task (Finger-v0:
nominal, mismatch, disturbance; the testbed twin with its unmodeled effects), as
``leaderboard.json`` and Markdown tables. Agents count over their training seeds (rliable's IQM
and 95 % interval, :mod:`~softrigid.experiments.rl_eval`). docs/rl.md, "The leaderboard".

    python docs/make_rl_tables.py   # docs/leaderboard.json/.md and experiments/agents/leaderboard.json

For another program (``softrigid reproduce``'s rl part): :func:`read_leaderboard` returns the
JSON as written, checked; ``file["boards"]`` is a list of boards, each with its ``env_id``,
``conditions`` and ``entries`` ranked by return in the first condition, an entry with
``results[condition][metric] = {"iqm", "low", "high"}``, ``scores[condition][metric]`` (one
list of per-episode values per run) and ``rank[condition]``. :func:`unranked_agents` names the
committed agents a file does not hold (a leaderboard older than the agents).
"""

from __future__ import annotations

import datetime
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
    "Board",
    "CONDITIONS",
    "TWIN_CONDITIONS",
    "BOARDS",
    "LEADERBOARD_FILE",
    "agent_groups",
    "committed_agents",
    "default_entries",
    "build_leaderboard",
    "build_leaderboards",
    "merge_leaderboards",
    "write_leaderboard",
    "read_leaderboard",
    "check_leaderboard",
    "unranked_agents",
    "format_leaderboard",
]

#: 2: a file of boards (one per task); 1 was one Finger-v0 board
FORMAT = 2
ROOT = pathlib.Path(__file__).resolve().parent
AGENTS = ROOT / "agents"
#: the packaged copy (package data beside the agents), what ``softrigid reproduce`` reads
LEADERBOARD_FILE = AGENTS / "leaderboard.json"
#: the per-episode scores kept in the file (what a reader can recompute one episode of)
KEPT_SCORES = ("steady_state_error", "return")


@dataclass(frozen=True)
class Condition:
    """A test condition: the env's kwargs, and the coupling law the controllers' model assumes
    (None: the plant's own); an agent's residual base uses that model too."""

    name: str
    description: str
    env_kwargs: Mapping[str, Any]
    controller_coupling: str | None = None


def _pulse() -> list[Any]:
    from softrigid.envs import Pulse

    return [Pulse(joint=2, start=5.0, duration=0.5, torque=0.5)]


#: The Finger-v0 conditions: random targets in each; mismatch as the paper's hardware had it
#: (plant neo-Hookean, the controllers' model linear).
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

#: The testbed twin (docs/models.md, "The testbed twin's effects"): random targets with every
#: effect of the preset (motor curve, friction, backlash, viscoelasticity, encoders), and the
#: ideal plant beside it (what the laws were derived for).
TWIN_CONDITIONS = (
    Condition(
        "twin",
        "the testbed twin, effects='testbed' (motor curve, friction, backlash, silicone "
        "hysteresis, encoders)",
        {"random_target": True, "effects": "testbed"},
    ),
    Condition("ideal", "the ideal testbed (effects=None)", {"random_target": True}),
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
        from softrigid.experiments.evaluate import make_policy

        coupling = condition.controller_coupling
        if self.kind == "agent":
            return lambda env: _agent(run, env, coupling)
        # the env's gains (config/gains.yml), the condition's controller model for pd:*
        own = {"coupling": coupling} if self.spec.startswith("pd:") and coupling else None
        return lambda env: make_policy(self.spec, env, None, controller=own)


def _agent(run: pathlib.Path | None, env: Any, coupling: str | None) -> Any:
    """The agent of ``run`` for ``env``; with ``coupling``, its residual base's model has that
    coupling law (the condition's controllers' model), not the plant's."""
    from softrigid.controllers import SB3Agent
    from softrigid.experiments.evaluate import load_agent, make_policy

    if run is None:
        raise ValueError("an agent entry needs a run folder")
    base = _config(run).get("residual_base")
    if coupling is None or base is None:
        return load_agent(f"sb3:{run}", env)
    agent = load_agent(f"sb3:{run}", env)  # the torque range and observation it was trained in
    assert isinstance(agent, SB3Agent)
    agent.base = make_policy(base, env, None, controller={"coupling": coupling})
    return agent


def _config(run: pathlib.Path) -> dict[str, Any]:
    """What a row says of an agent's configuration (its ``config.yml``): algorithm, residual
    base and range, observation, reward term, env kwargs and randomization."""
    import yaml

    config = yaml.safe_load((pathlib.Path(run) / "config.yml").read_text(encoding="utf-8"))
    resolved = config.get("resolved") or {}
    wrappers = {str(n): dict(k or {}) for n, k in resolved.get("env_wrapper", [])}
    residual = wrappers.get("softrigid.experiments.rl_wrappers.ResidualAction")
    seen = wrappers.get("softrigid.experiments.rl_wrappers.AgentObservation")
    shaped = wrappers.get("softrigid.experiments.rl_wrappers.ErrorReward")
    randomized = wrappers.get("softrigid.experiments.rl_wrappers.DomainRandomization")
    return {
        "algo": str(config.get("algo", "?")),
        "residual_base": None if residual is None else str(residual.get("base", "pd:none")),
        "residual_scale": None if residual is None else residual.get("scale"),
        "observation": list(seen.get("kinds", [])) if seen else [],
        "error_reward": shaped.get("weight") if shaped else None,
        "randomize": randomized or None,
        "env_kwargs": dict(resolved.get("env_kwargs") or {}),
        "base_model": None if residual is None else residual.get("controller"),
    }


def _label(c: Mapping[str, Any]) -> str:
    """A short name of an agent's configuration (:func:`_config`)."""
    algo = c["algo"].upper()
    base = c["residual_base"]
    name = algo if base is None else f"residual {algo} on {base}"
    if base is not None and c["residual_scale"] is not None:
        name += f" (+-{c['residual_scale']:g} N m)"
    if base is not None and (c.get("base_model") or {}).get("coupling"):
        name += f", its model {c['base_model']['coupling']}"
    parts = []
    # the plant it trained on where that is not the env's default: drawn per episode, or fixed
    trained = {k: v for k, v in (c["randomize"] or {}).items() if k != "seed"}
    trained.update({k: v for k, v in c["env_kwargs"].items() if k in ("coupling", "effects")})
    if trained:
        parts.append("trained on " + ", ".join(f"{k}={_short(v)}" for k, v in trained.items()))
    if c["observation"]:
        parts.append("obs " + "+".join(c["observation"]))
    if c["error_reward"] is not None:
        parts.append(f"L1 reward {c['error_reward']:g}")
    return name + (f", {', '.join(parts)}" if parts else "")


def _short(v: Any) -> str:
    if isinstance(v, (list, tuple)):
        return ",".join(str(x) for x in v)
    return str(v)


def committed_agents(root: pathlib.Path = AGENTS) -> list[pathlib.Path]:
    """Every committed agent folder under ``root``: rl-baselines3-zoo's ``ALGO/ENV_N`` (with
    ``ENV.zip``) and the earlier single-run folders ``NAME/`` (with ``model.zip`` or
    ``best_model.zip``), each with its ``config.yml``."""
    if not root.is_dir():
        return []
    found = []
    for p in sorted(root.iterdir()):
        if not p.is_dir():
            continue
        if (p / "config.yml").is_file():
            if (p / "model.zip").is_file() or (p / "best_model.zip").is_file():
                found.append(p)
            continue
        for run in sorted(p.glob("*_*"), key=_run_order):
            env = run.name.rsplit("_", 1)[0]
            if (run / "config.yml").is_file() and (run / f"{env}.zip").is_file():
                found.append(run)
    return found


def _env_of(run: pathlib.Path) -> str | None:
    import yaml

    try:
        config = yaml.safe_load((run / "config.yml").read_text(encoding="utf-8"))
        return str(config["env_id"])
    except (OSError, KeyError, TypeError, yaml.YAMLError):
        return None


def agent_groups(root: pathlib.Path = AGENTS, env_id: str = "softrigid/Finger-v0") -> list[Entry]:
    """The committed agents of ``env_id`` under ``root`` in rl-baselines3-zoo's layout
    (``ALGO/ENV_N``), grouped by configuration (runs that differ only by seed form one entry)."""
    env_name = env_id.replace("/", "-")
    groups: dict[str, Entry] = {}
    for run in sorted(root.glob(f"*/{env_name}_*"), key=_run_order):
        if not (run / "config.yml").is_file():
            continue
        label = _label(_config(run))
        groups.setdefault(label, Entry(label, "agent")).runs.append(run)
    return list(groups.values())


def _run_order(run: pathlib.Path) -> tuple[str, int]:
    algo, number = run.parent.name, run.name.rsplit("_", 1)[1]
    return algo, int(number) if number.isdigit() else 0


#: the controllers of each board: the paper's laws, the coupling-unaware PD, zero
_CONTROLLERS = {
    "softrigid/Finger-v0": ("pd:feedforward", "pd:feedback", "pd:no_kau", "pd:none", "zero"),
    "softrigid/Testbed-v0": ("pd:feedforward", "pd:feedback", "pd:none", "zero"),
}


def default_entries(
    env_id: str = "softrigid/Finger-v0", root: pathlib.Path = AGENTS
) -> list[Entry]:
    """The controllers of ``env_id``'s board and every committed agent of ``env_id``: the
    zoo-layout groups and, for Finger-v0, the earlier single-seed folders."""
    specs = _CONTROLLERS.get(env_id, ("pd:feedforward", "pd:none", "zero"))
    entries = [Entry(spec, "controller", spec=spec) for spec in specs]
    entries += agent_groups(root, env_id=env_id)
    for name in ("finger-ppo", "finger-residual-ppo"):
        if (root / name).is_dir() and env_id == "softrigid/Finger-v0":
            entries.append(Entry(f"{name} (seed 0, earlier)", "agent", runs=[root / name]))
    return entries


@dataclass(frozen=True)
class Board:
    """One table of the leaderboard: a task and its conditions."""

    env_id: str
    conditions: Sequence[Condition]


#: The boards ``python docs/make_rl_tables.py`` builds, in order.
BOARDS = (
    Board("softrigid/Finger-v0", CONDITIONS),
    Board("softrigid/Testbed-v0", TWIN_CONDITIONS),
)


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
    """One board: every entry in every condition on episodes ``seed .. seed + episodes - 1``,
    ranked (module docstring)."""
    entries = list(default_entries(env_id) if entries is None else entries)
    t0 = time.perf_counter()
    rows = []
    for entry in entries:
        results: dict[str, Any] = {}
        scores: dict[str, Any] = {}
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
                matrix = np.array([r[key] for r in per_run])
                point, low, high = iqm_interval(matrix, reps=reps)
                results[cond.name][key] = {"iqm": point, "low": low, "high": high}
            scores[cond.name] = {k: [r[k].tolist() for r in per_run] for k in KEPT_SCORES}
            if progress is not None:
                progress(f"{entry.name} / {cond.name}: return {results[cond.name]['return']}")
        row: dict[str, Any] = {
            "name": entry.name,
            "kind": entry.kind,
            "spec": entry.spec or None,
            "runs": [_relative(r) for r in entry.runs],
            "results": results,
            "scores": scores,
        }
        if entry.kind == "agent" and entry.runs:
            row["config"] = _config(entry.runs[0])
        rows.append(row)
    _rank(rows, [c.name for c in conditions])
    return {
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
        "runs; a controller is one run; an agent of fewer than 5 runs (training seeds) is an "
        "earlier screening kept for the record, not a number of the protocol",
        "ranked_by": "return IQM, per condition",
        "entries": rows,
        "wall_time_s": round(time.perf_counter() - t0, 1),
    }


def build_leaderboards(
    boards: Sequence[Board] = BOARDS,
    *,
    root: pathlib.Path = AGENTS,
    episodes: int = 20,
    seed: int = 0,
    reps: int = 1000,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """The leaderboard file: one board per :class:`Board`, each with the default entries of its
    env found under ``root``."""
    built = [
        build_leaderboard(
            default_entries(b.env_id, root),
            env_id=b.env_id,
            conditions=b.conditions,
            episodes=episodes,
            seed=seed,
            reps=reps,
            progress=progress,
        )
        for b in boards
    ]
    return _file(built)


def _file(boards: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    return {
        "format": FORMAT,
        "generated": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "boards": [dict(b) for b in boards],
        "wall_time_s": round(sum(float(b.get("wall_time_s", 0.0)) for b in boards), 1),
    }


def _rank(rows: list[dict[str, Any]], conditions: Sequence[str]) -> None:
    for cond in conditions:
        order = sorted(rows, key=lambda r: -r["results"][cond]["return"]["iqm"])
        for i, r in enumerate(order):
            r.setdefault("rank", {})[cond] = i + 1
    rows.sort(key=lambda r: r["rank"][conditions[0]])


def merge_leaderboards(*boards: Mapping[str, Any]) -> dict[str, Any]:
    """One board from boards built on the same env, episodes and conditions (entries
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


def _as_file(board: Mapping[str, Any]) -> dict[str, Any]:
    """A file of boards as it is, or one board (``entries`` at the top) as a file of one."""
    return dict(board) if "boards" in board else _file([board])


def write_leaderboard(
    board: Mapping[str, Any], folder: str | pathlib.Path, *, markdown: bool = True
) -> list[pathlib.Path]:
    """``folder/leaderboard.json`` (infinities as ``"inf"``) and, with ``markdown``,
    ``folder/leaderboard.md``; ``board`` is a file of boards or one board."""
    folder = pathlib.Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    data = _as_file(board)
    js = folder / "leaderboard.json"
    js.write_text(json.dumps(_json_number(data), indent=1) + "\n")
    if not markdown:
        return [js]
    md = folder / "leaderboard.md"
    md.write_text(format_leaderboard(data) + "\n")
    return [js, md]


def read_leaderboard(path: str | pathlib.Path) -> dict[str, Any]:
    """A leaderboard written by :func:`write_leaderboard` (a folder or the ``.json``), with
    ``"inf"`` read back as infinity and checked by :func:`check_leaderboard`: a file that is not
    JSON, of another format or missing what a reader needs is a ``ValueError`` naming the file
    and what was wrong."""
    p = pathlib.Path(path)
    if p.is_dir():
        p = p / "leaderboard.json"
    try:
        data = json.loads(p.read_text(encoding="utf-8"), parse_constant=float)
    except json.JSONDecodeError as err:
        raise ValueError(f"{p}: not a leaderboard: not JSON ({err})") from None

    def back(x: Any) -> Any:
        if x in ("inf", "-inf"):
            return float(x)
        if isinstance(x, dict):
            return {k: back(v) for k, v in x.items()}
        if isinstance(x, list):
            return [back(v) for v in x]
        return x

    data = back(data)
    check_leaderboard(data, str(p))
    return data


def check_leaderboard(data: Any, source: str = "leaderboard") -> None:
    """Refuse (``ValueError``) a leaderboard file that lacks what a reader uses: ``format``
    :data:`FORMAT`, a non-empty ``boards`` list, each board with ``env_id``, ``conditions``
    (each with a ``name``) and ``entries``, each entry with ``name``, ``kind`` (controller or
    agent), ``runs`` and, per condition, ``results`` of every metric as ``{"iqm", "low",
    "high"}`` and a ``rank``."""

    def fail(where: str, what: str) -> None:
        raise ValueError(f"{source}: not a leaderboard: {where}{what}")

    if not isinstance(data, dict):
        fail("", f"expected a JSON object, got {type(data).__name__}")
    if data.get("format") != FORMAT:
        fail("", f"leaderboard format {data.get('format')!r}; expected {FORMAT}")
    boards = data.get("boards")
    if not isinstance(boards, list) or not boards:
        fail("", "'boards' must be a non-empty list")
    for i, b in enumerate(boards):
        at = f"boards[{i}]"
        if not isinstance(b, dict):
            fail(at, ": expected an object")
        for key, kind in (("env_id", str), ("conditions", list), ("entries", list)):
            if not isinstance(b.get(key), kind):
                fail(at, f": {key!r} missing or not a {kind.__name__}")
        names = [c.get("name") if isinstance(c, dict) else None for c in b["conditions"]]
        if not names or not all(isinstance(n, str) for n in names):
            fail(at, ": every condition needs a 'name'")
        for j, e in enumerate(b["entries"]):
            where = f"{at}.entries[{j}]"
            if not isinstance(e, dict) or not isinstance(e.get("name"), str):
                fail(where, ": an entry needs a 'name'")
            if e.get("kind") not in ("controller", "agent") or not isinstance(e.get("runs"), list):
                fail(where, f" ({e['name']}): 'kind' controller or agent and a 'runs' list")
            for c in names:
                metrics = (e.get("results") or {}).get(c)
                if not isinstance(metrics, dict) or not isinstance(
                    (e.get("rank") or {}).get(c), int
                ):
                    fail(where, f" ({e['name']}): no results or rank for condition {c!r}")
                for m in METRICS:
                    cell = metrics.get(m)
                    if not isinstance(cell, dict) or not {"iqm", "low", "high"} <= set(cell):
                        fail(where, f" ({e['name']}): {c}.{m} must be {{iqm, low, high}}")


def unranked_agents(data: Mapping[str, Any], root: pathlib.Path = AGENTS) -> dict[str, Any]:
    """The committed agents (:func:`committed_agents` under ``root``) a leaderboard file does not
    hold: ``{"missing": [folder, ...]}`` of envs it has a board for (the file is older than
    them) and ``{"no_board": {folder: env_id}}`` of the others; and ``"gone"``: runs of the file
    no longer committed."""
    held = {r for b in data["boards"] for e in b["entries"] for r in e["runs"]}
    envs = {b["env_id"] for b in data["boards"]}
    missing, no_board = [], {}
    committed = set()
    for run in committed_agents(root):
        name = _relative(run)
        committed.add(name)
        if name in held:
            continue
        env = _env_of(run)
        if env in envs:
            missing.append(name)
        else:
            no_board[name] = env
    gone = sorted(r for r in held if r not in committed)
    return {"missing": missing, "no_board": no_board, "gone": gone}


def _cell(r: Mapping[str, Any]) -> str:
    point, low, high = r["iqm"], r["low"], r["high"]
    if point is None or (isinstance(point, float) and math.isinf(point)):
        return "never"
    text = f"{point:.3g}"
    finite = all(isinstance(v, (int, float)) and math.isfinite(v) for v in (low, high))
    if finite and low != high:
        text += f" [{low:.3g}, {high:.3g}]"
    return text


def _table(board: Mapping[str, Any]) -> str:
    """One board as a Markdown table: each entry's rank and metrics in the first condition,
    its steady-state error and return in the others."""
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


def format_leaderboard(board: Mapping[str, Any]) -> str:
    """Markdown: one table per board (a file of boards, or one board), each under a heading."""
    data = _as_file(board)
    parts = [f"### {b['env_id']}\n\n{_table(b)}" for b in data["boards"]]
    return "\n\n".join(parts)
