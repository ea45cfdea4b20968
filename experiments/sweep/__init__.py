"""``softrigid sweep``: a grid (or random draws) of evaluation or training trials, run on Ray.

Every point of the product of a sweep file's axes is one trial (an ``evaluate`` or ``train`` job
with the axes' values put in), run as one Ray task into its own run folder; the sweep folder holds
``sweep.yml``, ``results.jsonl``, ``results.csv``, the plots and ``trials/``. One job a module:
:mod:`.spec` (the file, its checks, the trials), :mod:`.trial` (running one trial), :mod:`.results`
(the folder's records), :mod:`.plots`, :mod:`.engine` (Ray: resources, :func:`run_sweep`). The
file format, the folder and the design: ``docs/sweeps.md``.
"""

from __future__ import annotations

from .engine import run_sweep, trial_resources
from .plots import plot_sweep
from .results import read_results
from .spec import (
    SweepError,
    expand_trials,
    find_sweep,
    load_sweep,
    shipped_sweeps,
    validate_sweep,
)
from .trial import run_trial

__all__ = [
    "SweepError",
    "load_sweep",
    "find_sweep",
    "shipped_sweeps",
    "validate_sweep",
    "expand_trials",
    "run_trial",
    "trial_resources",
    "run_sweep",
    "read_results",
    "plot_sweep",
]
