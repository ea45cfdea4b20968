"""``summary.md`` of ``softrigid reproduce``: the claims, where we differ from the paper, the RL agents
beside the controllers, the parts and the versions, from the summary's data. See
``docs/reproduce.md``."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


def _cell(value: Any) -> str:
    return str(value).replace("|", "\\|").replace("\n", " ")


def format_ours(ours: Any) -> str:
    if ours is None:
        return "-"
    if isinstance(ours, dict):
        return "; ".join(f"{k} = {_num(v)}" for k, v in ours.items())
    return _num(ours)


def _num(v: Any) -> str:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return str(v)
    return f"{v:.4g}"


#: summary.md's claim tables: (kind, title, what the kind means)
_KIND_TABLES = (
    (
        "paper",
        "Claims of the paper",
        "Statements of the paper that our run can contradict.",
    ),
    (
        "consistency",
        "Checks of our own code",
        "Not claims of the paper: checks that our simulation, controllers and tools do what they "
        "should where the answer is known (an exact model, the emulator against the simulation).",
    ),
)


def _claim_row(c: dict[str, Any]) -> str:
    cells = (
        c["id"],
        c["claim"],
        c["paper"],
        format_ours(c["ours"]),
        "yes" if c["agrees"] else "**no**",
        c.get("tolerance", ""),
        c["note"],
    )
    return "| " + " | ".join(_cell(x) for x in cells) + " |"


def _flipper_grid(summary: dict[str, Any]) -> list[str]:
    """The flipper's tracking errors over the frequency x K_P grid (no pass/fail: the paper gives
    no number), one table per policy."""
    part = summary["parts"].get("flipper")
    grid = ((part or {}).get("results") or {}).get("grid") if part and part["ok"] else None
    if not grid:
        return []
    lines = [
        "## Flipper tracking over frequency and K_P (reported, not judged)",
        "",
        f"rms tracking error (rad) of `{grid['amplitude']:g} sin(2 pi f t)`, K_D = {grid['K_D']:g} "
        "N m s/rad; figure: `flipper/flipper-grid.png`.",
        "",
        "| policy | K_P (N m/rad) | "
        + " | ".join(f"{f:g} Hz" for f in grid["frequencies_hz"])
        + " |",
        "|---|---|" + "---|" * len(grid["frequencies_hz"]),
    ]
    for spec, table in grid["rms_tracking_error"].items():
        for kp, row in zip(grid["K_P"], table):
            lines.append(f"| {spec} | {kp:g} | " + " | ".join(f"{v:.3g}" for v in row) + " |")
    return [*lines, ""]


def format_summary(summary: dict[str, Any], argv: Sequence[str]) -> str:
    """``summary.md``: the claims table, where we differ from the paper, the parts, the versions."""
    claims = summary["claims"]
    agree = sum(c["agrees"] for c in claims)
    failed = [n for n, e in summary["parts"].items() if not e["ok"]]
    lines = [
        "# softrigid reproduce",
        "",
        "Z. J. Patterson, C. Della Santina, D. Rus, *Modeling and Control of Intrinsically "
        "Elasticity Coupled Soft-Rigid Robots*, ICRA 2024, reproduced on the simulated robots.",
        "",
        f"`{' '.join(argv)}`: seed {summary['seed']}, {'quick' if summary['quick'] else 'full'} "
        f"run, {summary['wall_time_s']:.1f} s wall time ({summary['jobs']} job(s)); "
        f"**{agree} of {len(claims)} claims agree**; "
        + (f"parts that failed: {', '.join(failed)}." if failed else "every part ran."),
        "",
    ]
    for kind, title, words in _KIND_TABLES:
        rows = [c for c in claims if c.get("kind") == kind]
        if not rows:
            continue
        agree_kind = sum(c["agrees"] for c in rows)
        lines += [
            f"## {title}: {agree_kind} of {len(rows)} agree",
            "",
            words + " Each claim's tolerance is written next to it in "
            "`softrigid/experiments/claims.py`; a claim that does not agree is reported as such.",
            "",
            "| id | claim | paper | ours | agrees | tolerance | note |",
            "|---|---|---|---|---|---|---|",
        ]
        lines += [_claim_row(c) for c in rows]
        lines.append("")
    lines += _flipper_grid(summary)
    lines += ["## Where we differ from the paper", ""]
    for d in summary["differences"]:
        lines += [f"### {d['title']}", "", d["text"], ""]
    lines += _beyond(summary)
    lines += [
        "## Parts",
        "",
        "| part | ran | wall time (s) | files | note |",
        "|---|---|---|---|---|",
    ]
    for name, e in summary["parts"].items():
        note = e["error"] or (e["results"].get("skipped") if isinstance(e["results"], dict) else "")
        wall = "-" if e["wall_time_s"] is None else f"{e['wall_time_s']:.1f}"
        lines.append(
            f"| {name} | {'yes' if e['ok'] else '**no**'} | {wall} | "
            f"{_cell(', '.join(e['files']))} | {_cell(note or '')} |"
        )
    lines += ["", "## Versions", ""]
    lines += [f"- {k}: {v}" for k, v in summary["versions"].items()]
    return "\n".join(lines) + "\n"


def _beyond(summary: dict[str, Any]) -> list[str]:
    """The section "beyond the paper": the RL statements judged from the leaderboard and each
    agent beside the controllers on the same episodes (or why the part was skipped)."""
    rl = summary["parts"].get("rl")
    if rl is None:
        return []
    lines = ["## Beyond the paper: RL agents beside the controllers", ""]
    results = rl.get("results") or {}
    if not rl["ok"]:
        return [*lines, f"The rl part failed: {rl['error']}", ""]
    if results.get("skipped"):
        return [*lines, str(results["skipped"]), ""]
    lines += [
        f"Read from the leaderboard (`{results.get('leaderboard')}`, built "
        f"{results.get('generated') or '(no date)'}; `python docs/make_rl_tables.py` rebuilds it): "
        "every controller and committed agent on the same 20 seeded episodes, IQM over an agent's "
        "training seeds (rliable). Its tables are in `rl/rl.md`.",
        "",
        "| id | statement | ours | holds | note |",
        "|---|---|---|---|---|",
    ]
    for c in results.get("claims", []):
        holds = "yes" if c["agrees"] else "**no**"
        cells = [c["id"], c["claim"], c.get("ours") or "-", holds, c.get("note") or ""]
        lines.append("| " + " | ".join(_cell(str(x)) for x in cells) + " |")
    lines += [
        "",
        "| board | policy | steady-state error (rad, IQM) | return (IQM) |",
        "|---|---|---|---|",
    ]
    for name, agent in results.get("agents", {}).items():
        for policy, m in agent["metrics"].items():
            cells = [
                _num(m.get(k)) if m.get(k) is not None else "-"
                for k in ("steady_state_error", "return")
            ]
            lines.append(f"| {_cell(name)} | {_cell(policy)} | " + " | ".join(cells) + " |")
    return [*lines, ""]
