"""envs/task.py: the three task kinds, their goal sizes and the reference qbar_a(t) each gives."""

from __future__ import annotations

import math

import numpy as np
import pytest
from softrigid.envs.task import TASK_KINDS, Task
from tolerances import SAME_FORMULA


def _task(kind: str, **kw) -> Task:
    return Task(kind, (0.3, -0.2), (-1.0, -1.0), (1.0, 1.0), **kw)


@pytest.mark.parametrize(
    ("kind", "goal", "target"), [("regulate", 2, 2), ("track", 4, 2), ("force", 1, 1)]
)
def test_goal_and_target_sizes_for_two_actuators(kind, goal, target):
    assert _task(kind).goal_dim(2) == goal and _task(kind).target_dim(2) == target


def test_regulation_holds_the_target_and_tracking_follows_the_sine():
    target = np.array([[0.3, -0.2], [0.1, 0.4]])
    t = np.array([0.25, 1.3])
    np.testing.assert_array_equal(_task("regulate").qbar_a(target, t), target)
    expected = target * np.sin(2 * math.pi * 0.8 * t)[:, None]
    got = _task("track", frequency=0.8).qbar_a(target, t)
    np.testing.assert_allclose(got, expected, rtol=0, atol=SAME_FORMULA)


def test_a_users_reference_replaces_the_sine_and_is_checked():
    task = _task("track", reference=lambda t: [0.1 * t, -0.1 * t])
    got = task.qbar_a(np.zeros((2, 2)), np.array([1.0, 2.0]))
    np.testing.assert_allclose(got, [[0.1, -0.1], [0.2, -0.2]], rtol=0, atol=SAME_FORMULA)
    for bad in (lambda t: [4.0, 0.0], lambda t: [math.nan, 0.0], lambda t: [0.1], lambda t: "up"):
        with pytest.raises(ValueError, match=r"reference\(t=1\) returned .*: expected 2 finite"):
            _task("track", reference=bad).qbar_a(np.zeros((1, 2)), np.array([1.0]))


def test_an_unknown_kind_is_refused_with_the_kinds():
    assert TASK_KINDS == ("regulate", "track", "force")
    with pytest.raises(
        ValueError, match="task kind 'swim': expected one of regulate, track, force"
    ):
        _task("swim")
