"""Shared fixtures: every robot, every coupling model."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

import softrigid.envs as se  # noqa: E402

COUPLINGS = ("linear", "distance", "rejection", "neo_hookean")
ROBOTS = {
    "finger": se.FingerParams,
    "flipper": se.FlipperParams,
    "testbed": se.TestbedParams,
}


@pytest.fixture(params=COUPLINGS)
def coupling(request) -> str:
    return request.param


@pytest.fixture(params=list(ROBOTS))
def robot_params(request):
    return ROBOTS[request.param]()
