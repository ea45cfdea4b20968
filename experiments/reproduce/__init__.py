"""``softrigid reproduce``: the paper's results, and where we go beyond or disagree, in one command.

Eight parts (finger, flipper, identification, force, disturbance, stability, hil, rl) run on the
simulated robots and the twin with its effects, each into its own folder, isolated (one that raises is
reported and the others run); ``summary.md`` and ``summary.json`` hold the claims, of two kinds
(``paper``, ``consistency``: :mod:`softrigid.experiments.claims`), and where we differ. The package:
:mod:`.settings` (what each part runs with), one module per part, :mod:`.runner` (:func:`reproduce`,
the process pool), :mod:`.summary` (``summary.md``). See ``docs/reproduce.md``.
"""

from __future__ import annotations

from .common import Progress
from .disturbance import part_disturbance
from .finger import part_finger
from .flipper import part_flipper
from .force import part_force
from .hil import part_hil
from .identification import part_identification
from .rl import part_rl
from .runner import PART_FUNCTIONS, PART_STEPS, reproduce
from .settings import (
    PARTS,
    PD_SPECS,
    Settings,
    disturbance_settings,
    finger_settings,
    flipper_grid_settings,
    flipper_settings,
    force_settings,
    hil_settings,
    identification_settings,
    stability_settings,
)
from .stability import finger_stability_report, part_stability
from .summary import format_summary

__all__ = [
    "PARTS",
    "PART_FUNCTIONS",
    "PART_STEPS",
    "PD_SPECS",
    "Progress",
    "Settings",
    "reproduce",
    "format_summary",
    "finger_settings",
    "flipper_settings",
    "flipper_grid_settings",
    "identification_settings",
    "force_settings",
    "disturbance_settings",
    "stability_settings",
    "hil_settings",
    "finger_stability_report",
    "part_finger",
    "part_flipper",
    "part_identification",
    "part_force",
    "part_disturbance",
    "part_stability",
    "part_hil",
    "part_rl",
]
