"""The robots and coupling laws the suites run over: one list for the fixtures of tests/conftest.py
and for the tests that parametrize over them (a module, not conftest: several folders have a
conftest.py, and ``from conftest import`` would take whichever was loaded first)."""

import softrigid.envs as se

COUPLINGS = ("linear", "distance", "rejection", "neo_hookean")
ROBOTS = {
    "finger": se.FingerParams,
    "flipper": se.FlipperParams,
    "testbed": se.TestbedParams,
}
