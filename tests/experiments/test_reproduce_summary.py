"""experiments/reproduce/summary.py: summary.md's sections from a run's summary.json."""

from __future__ import annotations

from softrigid.experiments.reproduce.summary import _beyond


def _summary(rl: dict) -> dict:
    return {"parts": {"rl": rl}}


def test_the_rl_section_shows_the_statements_judged_from_the_leaderboard():
    claim = {
        "id": "rl-scratch-beats-none",
        "kind": "rl",
        "claim": "an agent trained from scratch beats pd:none | on both",
        "ours": "SAC (5 run(s)): steady-state error 0.0781 rad",
        "agrees": False,
        "note": "against pd:none",
    }
    agents = {
        "SAC (softrigid/Finger-v0, nominal)": {
            "env_id": "softrigid/Finger-v0",
            "metrics": {"agent:SAC": {"steady_state_error": 0.0781, "return": -29.44}},
        }
    }
    text = "\n".join(
        _beyond(
            _summary(
                {
                    "ok": True,
                    "error": None,
                    "results": {
                        "skipped": None,
                        "leaderboard": "agents/leaderboard.json",
                        "generated": "2026-12-18",
                        "claims": [claim],
                        "agents": agents,
                    },
                }
            )
        )
    )
    assert "built 2026-12-18" in text and "`rl/rl.md`" in text
    # the statement's row, its verdict, and a | inside a cell escaped so the table holds
    row = next(line for line in text.splitlines() if line.startswith("| rl-scratch-beats-none"))
    assert "| **no** |" in row and r"pd:none \| on both" in row
    assert "| SAC (softrigid/Finger-v0, nominal) | agent:SAC | 0.0781 | -29.44 |" in text


def test_a_skipped_or_failed_rl_part_says_why():
    skipped = {"ok": True, "error": None, "results": {"skipped": "skipped: no leaderboard"}}
    assert "skipped: no leaderboard" in _beyond(_summary(skipped))
    failed = {"ok": False, "error": "boom", "results": None}
    assert "The rl part failed: boom" in _beyond(_summary(failed))
    assert _beyond({"parts": {}}) == []
