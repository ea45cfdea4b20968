"""The leaderboard (softrigid.experiments.leaderboard): built from a small entry set, written and read
back, refused when malformed; and ``softrigid reproduce``'s rl part, which reads it."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
import softrigid.envs  # noqa: F401
from softrigid.experiments import reproduce as rp
from softrigid.experiments.leaderboard import (
    CONDITIONS,
    FORMAT,
    Condition,
    Entry,
    build_leaderboard,
    committed_agents,
    format_leaderboard,
    read_leaderboard,
    unranked_agents,
    write_leaderboard,
)

# its module-scoped fixture is built once: pytest-xdist's loadgroup keeps the file on one worker
pytestmark = pytest.mark.xdist_group("leaderboard")

pytest.importorskip("rliable", reason="the evaluation protocol needs rliable (the rl extra)")

SHORT = {"random_target": True, "max_episode_steps": 200}
TINY_CONDITIONS = [
    Condition("nominal", "random targets", SHORT),
    Condition("mismatch", "neo-Hookean plant", {**SHORT, "coupling": "neo_hookean"}, "linear"),
]


@pytest.fixture(scope="module")
def tiny_board():
    entries = [
        Entry("zero", "controller", spec="zero"),
        Entry("pd:none", "controller", spec="pd:none"),
        Entry("pd:feedforward", "controller", spec="pd:feedforward"),
    ]
    return build_leaderboard(entries, conditions=TINY_CONDITIONS, episodes=2, reps=100)


def test_a_board_ranks_writes_and_reads_back(tiny_board, tmp_path):
    board = tiny_board
    assert [e["name"] for e in board["entries"]] == ["pd:feedforward", "pd:none", "zero"]
    assert board["entries"][0]["rank"] == {"nominal": 1, "mismatch": 1}
    zero = board["entries"][2]
    assert zero["results"]["nominal"]["settling_time"]["iqm"] == math.inf  # never settles
    assert len(zero["scores"]["nominal"]["return"]) == 1  # one run (a controller) of 2 episodes
    assert len(zero["scores"]["nominal"]["return"][0]) == 2
    written = write_leaderboard(board, tmp_path)
    assert sorted(p.name for p in written) == ["leaderboard.json", "leaderboard.md"]
    assert write_leaderboard(board, tmp_path / "pkg", markdown=False) == [
        tmp_path / "pkg" / "leaderboard.json"
    ]
    back = read_leaderboard(tmp_path)
    assert back["format"] == FORMAT and len(back["boards"]) == 1
    (got,) = back["boards"]
    assert [e["name"] for e in got["entries"]] == [e["name"] for e in board["entries"]]
    for mine, theirs in zip(board["entries"], got["entries"]):
        for cond in ("nominal", "mismatch"):
            for metric, cell in mine["results"][cond].items():
                for k, v in cell.items():
                    assert theirs["results"][cond][metric][k] == pytest.approx(v, nan_ok=True)
    assert got["entries"][2]["results"]["nominal"]["settling_time"]["iqm"] == math.inf
    table = format_leaderboard(back)
    assert table.startswith("### softrigid/Finger-v0")
    assert "| 1 | pd:feedforward | 1 |" in table
    assert (tmp_path / "leaderboard.md").read_text().strip() == table


def test_the_mismatch_condition_gives_the_controllers_the_linear_model(tiny_board):
    from softrigid.controllers import CollocatedPD
    from softrigid.experiments.rl_eval import episode_scores

    ff = tiny_board["entries"][0]
    kw = TINY_CONDITIONS[1].env_kwargs
    scores = {
        coupling: episode_scores(
            "softrigid/Finger-v0",
            lambda env, c=coupling: CollocatedPD.for_env(
                env, compensation="feedforward", coupling=c
            ),
            episodes=2,
            env_kwargs=kw,
        )["return"]
        for coupling in ("linear", None)
    }
    got = ff["scores"]["mismatch"]["return"][0]
    np.testing.assert_allclose(got, scores["linear"], rtol=1e-12)
    assert not np.allclose(got, scores[None], rtol=1e-6)  # the exact model would differ


@pytest.mark.parametrize(
    "break_it, message",
    [
        (lambda d: d.update(format=1), "leaderboard format 1; expected 2"),
        (lambda d: d.update(boards=[]), "'boards' must be a non-empty list"),
        (lambda d: d["boards"][0].pop("entries"), "'entries' missing"),
        (
            lambda d: d["boards"][0]["entries"][1].pop("rank"),
            r"entries\[1\] \(pd:none\): no results",
        ),
        (
            lambda d: d["boards"][0]["entries"][0]["results"]["mismatch"]["return"].pop("low"),
            r"mismatch.return must be \{iqm, low, high\}",
        ),
        (lambda d: d["boards"][0]["entries"][2].update(kind="robot"), "'kind' controller or agent"),
    ],
)
def test_a_malformed_leaderboard_is_refused_naming_what_is_wrong(
    tiny_board, tmp_path, break_it, message
):
    write_leaderboard(tiny_board, tmp_path)
    path = tmp_path / "leaderboard.json"
    data = json.loads(path.read_text())
    break_it(data)
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=f"{path}: not a leaderboard: .*{message}"):
        read_leaderboard(path)


def test_a_file_that_is_not_json_is_refused(tmp_path):
    path = tmp_path / "leaderboard.json"
    path.write_text("{'boards': ")
    with pytest.raises(ValueError, match="not a leaderboard: not JSON"):
        read_leaderboard(path)


# ------------------------------------------------------------------- the rl part of reproduce


def _agent_row(board, name, base, sse, ret, runs):
    """A fake agent row: pd:none's results with the steady-state error and return set."""
    row = copy.deepcopy(next(e for e in board["entries"] if e["name"] == "pd:none"))
    row.update(name=name, kind="agent", spec=None, runs=runs, config={"residual_base": base})
    for cond in ("nominal", "mismatch"):
        row["results"][cond]["steady_state_error"] = {
            "iqm": sse,
            "low": sse - 0.01,
            "high": sse + 0.01,
        }
        row["results"][cond]["return"] = {"iqm": ret, "low": ret - 1, "high": ret + 1}
    row.pop("scores")  # no per-episode scores: nothing to evaluate again
    return row


def _agents_folder(tmp_path):
    """A committed-agents folder with one zoo-layout Finger-v0 agent and one of a task with no
    board."""
    root = tmp_path / "experiments" / "agents"
    for algo, env in (("ppo", "softrigid-Finger-v0"), ("sac", "softrigid-TestbedForce-v0")):
        run = root / algo / f"{env}_1"
        run.mkdir(parents=True)
        (run / "config.yml").write_text(f"env_id: {env.replace('-', '/', 1)}\nalgo: {algo}\n")
        (run / f"{env}.zip").write_bytes(b"not read here")
    return root


def test_the_rl_part_reads_a_given_leaderboard_and_judges_from_it(
    tiny_board, tmp_path, monkeypatch
):
    board = copy.deepcopy(tiny_board)
    none = next(e for e in board["entries"] if e["name"] == "pd:none")
    sse = none["results"]["nominal"]["steady_state_error"]["iqm"]
    ret = none["results"]["nominal"]["return"]["iqm"]
    good = _agent_row(board, "residual PPO on pd:none", "pd:none", sse / 2, ret / 2, ["a/b_1"])
    bad = _agent_row(board, "PPO", None, sse * 2, ret * 2, ["a/b_2"])
    board["entries"] += [good, bad]
    for i, e in enumerate(
        sorted(board["entries"], key=lambda e: -e["results"]["nominal"]["return"]["iqm"])
    ):
        e["rank"] = {"nominal": i + 1, "mismatch": i + 1}
    board["entries"].sort(key=lambda e: e["rank"]["nominal"])
    write_leaderboard(board, tmp_path / "lb")
    root = _agents_folder(tmp_path)
    monkeypatch.setattr(rp.rl, "AGENTS_DIR", root)
    out = tmp_path / "out"
    out.mkdir()
    result = rp.part_rl(out, rp.Settings(quick=True, seed=0), rp.Progress("rl", 1, None, False),
                        leaderboard=tmp_path / "lb" / "leaderboard.json")  # fmt: skip
    assert result["skipped"] is None
    claims = {c["id"]: c for c in result["claims"]}
    assert claims["rl-compensated-leads"]["agrees"]  # pd:feedforward settles, no agent does
    assert claims["rl-residual-beats-none"]["agrees"]
    assert "residual PPO on pd:none" in claims["rl-residual-beats-none"]["ours"]
    assert not claims["rl-scratch-beats-none"]["agrees"]  # the from-scratch row is worse
    assert not claims["rl-twin-residual"]["agrees"]  # no twin board in this file
    assert "no softrigid/Testbed-v0 board" in claims["rl-twin-residual"]["note"]
    # the committed Finger-v0 agent is not in the file: older than the agents, said so
    current = claims["rl-leaderboard-current"]
    assert not current["agrees"] and "softrigid-Finger-v0_1" in current["note"]
    assert list(result["unranked"]["no_board"].values()) == ["softrigid/TestbedForce-v0"]
    assert set(result["unranked"]["gone"]) == {"a/b_1", "a/b_2"}
    rows = result["boards"][0]["entries"]
    assert [r["rank"]["nominal"] for r in rows] == list(range(1, 6))
    rank = {r["name"]: r["rank"]["nominal"] for r in rows}
    assert rank["residual PPO on pd:none"] < rank["pd:none"] < rank["PPO"]
    assert "agent:PPO" in result["agents"]["PPO (softrigid/Finger-v0, nominal)"]["metrics"]
    md = (out / "rl.md").read_text()
    assert (
        "| rl-scratch-beats-none |" in md
        and f"| {rank['residual PPO on pd:none']} | residual PPO on pd:none | 1 |" in md
    )
    assert json.loads((out / "rl.json").read_text())["claims"][1]["agrees"] is True


def test_the_rl_part_fails_clearly_on_a_malformed_leaderboard(tmp_path, monkeypatch):
    monkeypatch.setattr(rp.rl, "AGENTS_DIR", _agents_folder(tmp_path))
    bad = tmp_path / "leaderboard.json"
    bad.write_text(json.dumps({"format": FORMAT, "boards": [{"env_id": "softrigid/Finger-v0"}]}))
    with pytest.raises(ValueError, match=r"leaderboard.json: not a leaderboard: boards\[0\]: "):
        rp.part_rl(tmp_path, rp.Settings(quick=True, seed=0), rp.Progress("rl", 1, None, False),
                   leaderboard=bad)  # fmt: skip
    missing = rp.part_rl(tmp_path, rp.Settings(quick=True, seed=0),
                         rp.Progress("rl", 1, None, False), leaderboard=tmp_path / "none.json")  # fmt: skip
    assert missing["skipped"].startswith("skipped: no leaderboard at")


def test_committed_agents_and_the_ones_a_leaderboard_lacks(tiny_board, tmp_path):
    root = _agents_folder(tmp_path)
    (root / "finger-old").mkdir()
    (root / "finger-old" / "config.yml").write_text("env_id: softrigid/Finger-v0\n")
    (root / "finger-old" / "model.zip").write_bytes(b"x")
    (root / "ppo" / "softrigid-Finger-v0_2").mkdir()  # no model: not an agent
    names = [p.relative_to(root).as_posix() for p in committed_agents(root)]
    assert names == ["finger-old", "ppo/softrigid-Finger-v0_1", "sac/softrigid-TestbedForce-v0_1"]
    board = copy.deepcopy(tiny_board)
    board["entries"].append(
        _agent_row(board, "old", None, 1.0, -100.0, [str((root / "finger-old").resolve())])
    )
    file = {"boards": [board]}
    lacks = unranked_agents(file, root)
    assert [p.rsplit("/", 2)[-2:] for p in lacks["missing"]] == [["ppo", "softrigid-Finger-v0_1"]]
    assert len(lacks["no_board"]) == 1 and lacks["gone"] == []


def test_the_shipped_conditions_are_the_documented_ones():
    assert [c.name for c in CONDITIONS] == ["nominal", "mismatch", "disturbance"]
    from softrigid.experiments.leaderboard import BOARDS, TWIN_CONDITIONS

    assert [b.env_id for b in BOARDS] == ["softrigid/Finger-v0", "softrigid/Testbed-v0"]
    assert TWIN_CONDITIONS[0].env_kwargs["effects"] == "testbed"


def test_a_statement_speaks_for_the_entry_with_five_seeds(tiny_board):
    board = copy.deepcopy(tiny_board)
    none = next(e for e in board["entries"] if e["name"] == "pd:none")
    sse = none["results"]["nominal"]["steady_state_error"]["iqm"]
    ret = none["results"]["nominal"]["return"]["iqm"]
    lucky = _agent_row(board, "one lucky seed", "pd:none", sse / 2, ret / 2, ["a/1"])
    seeded = _agent_row(
        board, "five seeds", "pd:none", sse * 2, ret * 2, [f"b/{i}" for i in range(5)]
    )
    lucky["rank"], seeded["rank"] = {"nominal": 1, "mismatch": 1}, {"nominal": 9, "mismatch": 9}
    board["entries"] += [lucky, seeded]
    unranked = {"missing": [], "no_board": {}, "gone": []}
    rows = {r["id"]: r for r in rp.rl.judge_rl({"boards": [board]}, unranked)}
    assert rows["rl-residual-beats-none"]["ours"].startswith("five seeds (5 run(s))")
    assert not rows["rl-residual-beats-none"]["agrees"]  # the one lucky seed does not count
    assert rows["rl-leaderboard-current"]["agrees"]


def _twin_row(name, kind, sse, ret, config=None, runs=5, rank=1):
    m = lambda v, d: {"iqm": v, "low": v - d, "high": v + d}  # noqa: E731
    return {
        "name": name,
        "kind": kind,
        "runs": [f"r{i}" for i in range(runs)] if kind == "agent" else [],
        "config": config,
        "results": {"twin": {"steady_state_error": m(sse, 0.01), "return": m(ret, 2.0)}},
        "rank": {"twin": rank},
    }


@pytest.mark.parametrize(
    "plain_sse, drawn_sse, transfer, no_gain",
    [
        (0.15, 0.16, True, True),  # as measured: both beat the law, randomization no better
        (0.15, 0.05, True, False),  # randomization lowers the error: the statement disagrees
        (0.35, 0.34, False, True),  # agents worse than the law on the twin
    ],
)
def test_the_twin_transfer_and_randomization_statements_can_fail(
    plain_sse, drawn_sse, transfer, no_gain
):
    law = _twin_row("pd:feedback", "controller", 0.28, -80.0, rank=3)
    plain = _twin_row("SAC", "agent", plain_sse, -30.0 if transfer else -90.0, {"algo": "sac"})
    drawn = _twin_row(
        "SAC, randomized", "agent", drawn_sse, -35.0 if transfer else -95.0,
        {"algo": "sac", "randomize": {"link_mass": [0.8, 1.2]}}, rank=2,
    )  # fmt: skip
    twin = _twin_row("residual on the twin", "agent", 0.03, -10.0, rank=0)
    twin["config"] = {
        "algo": "ppo",
        "residual_base": "pd:feedback",
        "env_kwargs": {"effects": "testbed"},
    }
    board = {"boards": [{"env_id": "softrigid/Testbed-v0", "entries": [twin, plain, drawn, law]}]}
    judges = {sid: judge for sid, _, judge in rp.rl.RL_STATEMENTS}
    ours, agrees, note = judges["rl-twin-transfer"](board)
    assert agrees is transfer and "residual" not in ours  # the twin-trained residual is not picked
    ours, agrees, note = judges["rl-twin-randomization"](board)
    assert agrees is no_gain and ours.startswith("SAC, randomized") and "without: SAC" in note
