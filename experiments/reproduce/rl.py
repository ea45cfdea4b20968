"""The ``rl`` part of ``softrigid reproduce``: the leaderboard (``experiments/agents/leaderboard.json``,
package data; ``python docs/make_rl_tables.py`` writes it) read and reported, the committed agents
beside the controllers on the same episodes, its RL statements judged from it, the agents committed
since it was built named, and one episode of each agent entry evaluated again against the
leaderboard's own score; skipped, with the reason, when there is no leaderboard or no agent. See
``docs/reproduce.md`` and ``docs/rl.md``, "The leaderboard"."""

from __future__ import annotations

import importlib.util
import math
import pathlib
from collections.abc import Callable, Mapping
from typing import Any

from ..checks import atomic_write_text
from .common import Progress, write_json
from .settings import (
    AGENTS_DIR,
    Settings,
)

#: relative agreement of one episode's return evaluated again with the leaderboard's (the batched
#: and the sequential rollout agree to rounding; an agent file changed since gives more)
REPEAT_RTOL = 1e-4
#: training seeds an agent entry needs to speak for its configuration (docs/rl.md's protocol)
MIN_SEEDS = 5


def agent_folders(root: pathlib.Path | None = None) -> list[pathlib.Path]:
    """The committed agent folders under ``root`` (default :data:`AGENTS_DIR`): rl-baselines3-zoo's
    ``ALGO/ENV_N`` and the earlier ``NAME/`` run folders."""
    from ..leaderboard import committed_agents

    return committed_agents(AGENTS_DIR if root is None else root)


def part_rl(
    out: pathlib.Path, s: Settings, bar: Progress, *, leaderboard: pathlib.Path | None = None
) -> dict[str, Any]:
    """Read the leaderboard (``leaderboard``, default ``AGENTS_DIR/leaderboard.json``), write
    ``rl.json`` and ``rl.md`` (its tables, the statements judged, the agents it does not hold) and
    evaluate one episode of each agent entry again; skipped when there is no agent or no
    leaderboard; a malformed leaderboard is an error naming what was wrong."""
    from ..leaderboard import read_leaderboard, unranked_agents

    root = AGENTS_DIR
    path = root / "leaderboard.json" if leaderboard is None else pathlib.Path(leaderboard)
    folders = agent_folders(root)
    if not folders and leaderboard is None:
        reason = "skipped: no committed agent under experiments/agents/ yet"
    elif not path.is_file():
        reason = f"skipped: no leaderboard at {path} (python docs/make_rl_tables.py writes it)"
    else:
        reason = None
    if reason is not None:
        atomic_write_text(out / "rl.txt", reason + "\n")
        bar.update("skipped")
        return {"skipped": reason, "agents": {}}
    board = read_leaderboard(path)
    stale = unranked_agents(board, root)
    claims = judge_rl(board, stale)
    # runs are named relative to the package root (softrigid/), the parent of experiments/
    repeated = _repeat_episodes(board, root.parent.parent, s.seed, per_board=1 if s.quick else None)
    claims.append(_repeats_row(repeated))
    bar.update("leaderboard")
    for _ in folders[1:]:  # the runner counts one step per agent folder
        bar.update("")
    results = {
        "skipped": None,
        "leaderboard": str(path),
        "generated": board.get("generated"),
        "boards": [_rows(b) for b in board["boards"]],
        "claims": claims,
        "unranked": stale,
        "repeated": repeated,
        "agents": _beside(board),
    }
    write_json(out / "rl.json", results)
    atomic_write_text(out / "rl.md", _markdown(board, claims, stale, repeated, path))
    return results


def _rows(b: Mapping[str, Any]) -> dict[str, Any]:
    """A board's entries as the rl part reports them: rank, runs and each condition's
    steady-state error and return (IQM, interval)."""
    return {
        "env_id": b["env_id"],
        "conditions": [c["name"] for c in b["conditions"]],
        "entries": [
            {
                "name": e["name"],
                "kind": e["kind"],
                "runs": len(e["runs"]),
                "rank": e["rank"],
                "results": {
                    c: {k: e["results"][c][k] for k in ("steady_state_error", "return")}
                    for c in e["results"]
                },
            }
            for e in b["entries"]
        ],
    }


def _beside(board: Mapping[str, Any]) -> dict[str, Any]:
    """Each agent entry beside its board's controllers in the first condition (IQM steady-state
    error and return), in the shape summary.md's "Beyond the paper" table reads."""
    out: dict[str, Any] = {}
    for b in board["boards"]:
        first = b["conditions"][0]["name"]
        controllers = [e for e in b["entries"] if e["kind"] == "controller"]
        for e in b["entries"]:
            if e["kind"] != "agent":
                continue
            metrics = {
                ("agent:" + e["name"] if x is e else x["name"]): {
                    "steady_state_error": x["results"][first]["steady_state_error"]["iqm"],
                    "return": x["results"][first]["return"]["iqm"],
                }
                for x in [e, *controllers]
            }
            out[f"{e['name']} ({b['env_id']}, {first})"] = {
                "env_id": b["env_id"],
                "metrics": metrics,
            }
    return out


# ----------------------------------------------------------------------- the statements judged


def _entries(board: Mapping[str, Any], env_id: str) -> list[dict[str, Any]] | None:
    for b in board["boards"]:
        if b["env_id"] == env_id:
            return b["entries"]
    return None


def _base_of(e: Mapping[str, Any]) -> str | None:
    return (e.get("config") or {}).get("residual_base")


def _beats(agent: Mapping[str, Any], ref: Mapping[str, Any], cond: str) -> bool:
    """``agent`` beats ``ref`` in ``cond`` on steady-state error and return, its interval
    excluding ``ref``'s point (a one-run agent: its point)."""
    a, r = agent["results"][cond], ref["results"][cond]
    high = a["steady_state_error"]["high"]
    low = a["return"]["low"]
    high = a["steady_state_error"]["iqm"] if high is None or math.isnan(high) else high
    low = a["return"]["iqm"] if low is None or math.isnan(low) else low
    return high < r["steady_state_error"]["iqm"] and low > r["return"]["iqm"]


def _fmt(e: Mapping[str, Any], cond: str) -> str:
    m = e["results"][cond]
    return (
        f"{e['name']} ({len(e['runs']) or 1} run(s)): steady-state error "
        f"{m['steady_state_error']['iqm']:.3g} rad, return {m['return']['iqm']:.4g}"
    )


def _agent_beats(
    env_id: str, cond: str, ref: str, pick: Callable[[Mapping[str, Any]], bool]
) -> Callable[[Mapping[str, Any]], tuple[str | None, bool, str]]:
    """The statement "an agent that ``pick`` selects beats controller ``ref`` in ``cond``"."""

    def judge(board: Mapping[str, Any]) -> tuple[str | None, bool, str]:
        entries = _entries(board, env_id)
        if entries is None:
            return None, False, f"no {env_id} board in the leaderboard"
        base = next((e for e in entries if e["name"] == ref), None)
        agents = [e for e in entries if e["kind"] == "agent" and pick(e)]
        if base is None or not agents:
            return None, False, f"no {'agent' if base else ref} to compare on the {env_id} board"
        # issue 18's protocol counts an agent over >= 5 training seeds: such an entry when the
        # board has one, else the best of the others (its row says how many runs it has)
        seeded = [e for e in agents if len(e["runs"]) >= MIN_SEEDS]
        best = min(seeded or agents, key=lambda e: e["rank"][cond])
        agrees = _beats(best, base, cond)
        return _fmt(best, cond), agrees, f"against {_fmt(base, cond)}"

    return judge


def _compensated_lead(board: Mapping[str, Any]) -> tuple[str | None, bool, str]:
    entries = _entries(board, "softrigid/Finger-v0")
    if entries is None:
        return None, False, "no softrigid/Finger-v0 board in the leaderboard"
    laws = [e for e in entries if e["name"] in ("pd:feedforward", "pd:feedback")]
    agents = [e for e in entries if e["kind"] == "agent"]
    if not laws or not agents:
        return None, False, "no compensated law or no agent on the board"
    sse = lambda e: e["results"]["nominal"]["steady_state_error"]["iqm"]  # noqa: E731
    law, agent = min(laws, key=sse), min(agents, key=sse)
    return _fmt(law, "nominal"), sse(law) < sse(agent), f"the best agent: {_fmt(agent, 'nominal')}"


def _on_the_model(e: Mapping[str, Any]) -> bool:
    """An agent from scratch trained on the ideal plant (no residual base, no twin effects)."""
    config = e.get("config") or {}
    return _base_of(e) is None and not (config.get("env_kwargs") or {}).get("effects")


def _randomization_no_gain(board: Mapping[str, Any]) -> tuple[str | None, bool, str]:
    """Domain randomization does not lower the twin's steady-state error: the randomized agents'
    interval is not below the plain agents' IQM (same algorithm, both trained on the model)."""
    entries = _entries(board, "softrigid/Testbed-v0")
    if entries is None:
        return None, False, "no softrigid/Testbed-v0 board in the leaderboard"
    agents = [e for e in entries if e["kind"] == "agent" and _on_the_model(e)]
    drawn = [e for e in agents if (e.get("config") or {}).get("randomize")]
    plain = [e for e in agents if not (e.get("config") or {}).get("randomize")]
    pairs = [(d, p) for d in drawn for p in plain if d["config"]["algo"] == p["config"]["algo"]]
    if not pairs:
        return None, False, "no randomized agent beside the same agent without on the board"
    d, p = pairs[0]
    sse = lambda e: e["results"]["twin"]["steady_state_error"]  # noqa: E731
    high = sse(d)["high"]
    high = sse(d)["iqm"] if high is None or math.isnan(high) else high
    return _fmt(d, "twin"), not high < sse(p)["iqm"], f"without: {_fmt(p, 'twin')}"


#: (id, statement, judge): what docs/rl.md and issue 18 say of the agents, judged from the
#: leaderboard; each can disagree (a statement that does not hold is reported as such).
RL_STATEMENTS: tuple[tuple[str, str, Callable[[Mapping[str, Any]], Any]], ...] = (
    (
        "rl-compensated-leads",
        "Finger-v0, nominal: the paper's compensated law has a lower steady-state error than "
        "every committed agent",
        _compensated_lead,
    ),
    (
        "rl-residual-beats-none",
        "Finger-v0, nominal: a residual agent on pd:none beats pd:none on steady-state error and "
        "return (its 95 % interval excluding pd:none)",
        _agent_beats("softrigid/Finger-v0", "nominal", "pd:none", lambda e: _base_of(e) == "pd:none"),
    ),
    (
        "rl-scratch-beats-none",
        "Finger-v0, nominal: an agent trained from scratch beats pd:none on steady-state error "
        "and return (issue 18's bar)",
        _agent_beats("softrigid/Finger-v0", "nominal", "pd:none", lambda e: _base_of(e) is None),
    ),
    (
        "rl-mismatch-residual",
        "Finger-v0, coupling-law mismatch: a residual agent on pd:feedforward (its model linear, "
        "the plant neo-Hookean) beats pd:feedforward with the same model",
        _agent_beats(
            "softrigid/Finger-v0", "mismatch", "pd:feedforward",
            lambda e: _base_of(e) == "pd:feedforward",
        ),
    ),
    (
        "rl-twin-residual",
        "Testbed-v0 twin with its unmodeled effects: a residual agent on pd:feedback beats "
        "pd:feedback",
        _agent_beats(
            "softrigid/Testbed-v0", "twin", "pd:feedback", lambda e: _base_of(e) == "pd:feedback"
        ),
    ),
    (
        "rl-twin-transfer",
        "Testbed-v0 twin: an agent trained from scratch on the ideal plant (the model) beats "
        "pd:feedback, the law built from the same model",
        _agent_beats("softrigid/Testbed-v0", "twin", "pd:feedback", _on_the_model),
    ),
    (
        "rl-twin-randomization",
        "Testbed-v0 twin: domain randomization over coupling stiffness and link mass does not "
        "lower the steady-state error of the same agent trained on the model without it",
        _randomization_no_gain,
    ),
)  # fmt: skip


def judge_rl(board: Mapping[str, Any], unranked: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Each of :data:`RL_STATEMENTS` judged on ``board``, and whether the leaderboard holds
    every committed agent of its tasks (``unranked``: :func:`~..leaderboard.unranked_agents`):
    rows ``{id, kind, claim, ours, agrees, note}``."""
    rows = []
    for id_, claim, judge in RL_STATEMENTS:
        try:
            ours, agrees, note = judge(board)
        except (KeyError, TypeError) as err:  # a board without what the statement reads
            ours, agrees, note = None, False, f"not evaluated: {type(err).__name__}: {err}"
        rows.append(
            {
                "id": id_,
                "kind": "rl",
                "claim": claim,
                "ours": ours,
                "agrees": bool(agrees),
                "note": note,
            }
        )
    missing = list(unranked["missing"])
    rows.append(
        {
            "id": "rl-leaderboard-current",
            "kind": "rl",
            "claim": "the leaderboard holds every committed agent of its tasks",
            "ours": f"{len(missing)} committed agent(s) not in it",
            "agrees": not missing,
            "note": (
                "older than the committed agents: " + ", ".join(missing) + "; run python "
                "docs/make_rl_tables.py"
                if missing
                else f"built {board.get('generated') or '(no date)'}"
            ),
        }
    )
    return rows


def _repeat_episodes(
    board: Mapping[str, Any], package: pathlib.Path, seed: int, per_board: int | None = None
) -> dict[str, Any]:
    """One episode (the leaderboard's first, or ``seed`` when it holds it) of the first run of
    each agent entry in each board's first condition, evaluated again with ``softrigid evaluate``,
    against the leaderboard's score of that episode: ``{entry: {"return", "leaderboard",
    "agrees"}}``; only the ``per_board`` best-ranked agent entries of each board when given
    (``--quick``); empty, with the reason, without stable-baselines3."""
    if importlib.util.find_spec("stable_baselines3") is None:
        return {"skipped": "stable-baselines3 is not installed (pip install -e '.[rl]')"}
    from ..evaluate import EvaluationJob, evaluate

    out: dict[str, Any] = {}
    for b in board["boards"]:
        cond = b["conditions"][0]
        first, last = b["seeds"]
        episode = seed if first <= seed <= last else first
        kwargs = {k: _literal(v) for k, v in cond["env_kwargs"].items()}
        agents = [e for e in b["entries"] if e["kind"] == "agent" and e["runs"] and "scores" in e]
        for e in agents[:per_board]:
            run = package / e["runs"][0]
            if not run.exists():
                out[e["name"]] = {"error": f"{run} is not committed any more"}
                continue
            spec = f"sb3:{run}"
            metrics, _ = evaluate(
                EvaluationJob(b["env_id"], (spec,), episodes=1, seed=episode, env_kwargs=kwargs),
                progress=False,
            )
            got = float(metrics[spec]["return"])
            want = float(e["scores"][cond["name"]]["return"][0][episode - first])
            out[e["name"]] = {
                "env_id": b["env_id"],
                "episode": episode,
                "return": got,
                "leaderboard": want,
                "agrees": math.isclose(got, want, rel_tol=REPEAT_RTOL, abs_tol=1e-9),
            }
    return out


def _repeats_row(repeated: Mapping[str, Any]) -> dict[str, Any]:
    """The statement "one episode of each agent, evaluated again, gives the leaderboard's
    score" as a row of :func:`judge_rl`."""
    checked = {k: r for k, r in repeated.items() if k != "skipped"}
    differ = [k for k, r in checked.items() if not r.get("agrees")]
    if "skipped" in repeated:
        ours, note = None, f"not evaluated: {repeated['skipped']}"
    else:
        ours = f"{len(checked) - len(differ)} of {len(checked)} agent entries the same"
        note = "differ: " + ", ".join(differ) if differ else f"relative tolerance {REPEAT_RTOL:g}"
    return {
        "id": "rl-leaderboard-repeats",
        "kind": "rl",
        "claim": "one episode of each agent entry, evaluated again, gives the leaderboard's return",
        "ours": ours,
        "agrees": "skipped" not in repeated and not differ,
        "note": note,
    }


def _literal(text: Any) -> Any:
    """A condition's env kwarg as the leaderboard writes it (``str(value)``) back to its value."""
    import ast

    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def _markdown(
    board: Mapping[str, Any],
    claims: list[dict[str, Any]],
    unranked: Mapping[str, Any],
    repeated: Mapping[str, Any],
    path: pathlib.Path,
) -> str:
    from ..leaderboard import format_leaderboard

    lines = [
        "# RL agents beside the controllers: the leaderboard",
        "",
        f"Read from `{path}` (built {board.get('generated') or '(no date)'}, "
        f"{board.get('wall_time_s', '?')} s of evaluation).",
        "",
        format_leaderboard(board),
        "",
        "## Statements judged from it",
        "",
        "| id | statement | ours | holds | note |",
        "|---|---|---|---|---|",
    ]
    for c in claims:
        lines.append(
            f"| {c['id']} | {c['claim']} | {c['ours'] or '-'} | {'yes' if c['agrees'] else '**no**'} "
            f"| {c['note']} |"
        )
    if unranked["no_board"]:
        lines += ["", "Committed agents of tasks without a board: " + ", ".join(
            f"{k} ({v})" for k, v in unranked["no_board"].items()
        ) + "."]  # fmt: skip
    if unranked["gone"]:
        lines += ["", "Runs of the leaderboard no longer committed: " + ", ".join(unranked["gone"])]
    lines += ["", "## One episode of each agent evaluated again", ""]
    if "skipped" in repeated:
        lines.append(f"skipped: {repeated['skipped']}")
    for name, r in repeated.items():
        if name == "skipped":
            continue
        if "error" in r:
            lines.append(f"- {name}: {r['error']}")
        else:
            lines.append(
                f"- {name}: episode {r['episode']}: return {r['return']:.6g} now, "
                f"{r['leaderboard']:.6g} in the leaderboard ({'same' if r['agrees'] else '**differs**'})"
            )
    return "\n".join(lines) + "\n"
