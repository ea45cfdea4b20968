"""``softrigid reproduce``: the paper's results, and where we go beyond or disagree, in one command.

    softrigid reproduce [--out runs/reproduce] [--quick] [--only NAME[,NAME...]] [--jobs N] [--seed S]

Every part runs on the simulated robots (the hardware-in-the-loop part on the in-process emulator), has
its own folder in ``--out`` and a progress bar, and is reported in ``summary.md`` and
``summary.json``; a part that raises is reported with its error and does not stop the others. Parts:

``finger`` (Fig. 3)
    the compensated regulator (feedforward, feedback) against the coupling-unaware PD in both readings
    (the whole coupling dropped, the code's ``pd:none``; only ``K_au qbar_u`` dropped, ``pd:no-K_au``),
    paper parameters, gains and reference ``(-1.1, 0.7)``, 20 s from rest.
``flipper`` (Fig. 4)
    regulation to 0.6 rad and tracking of ``0.5 sin(pi t)``, ours against ``pd:none``, and a strip of
    rendered snapshots along the tracking trajectory.
``identification`` (Fig. 5, the R^2 ranking)
    ``collect`` of 90 trials on a simulated neo-Hookean testbed with measurement noise, ``identify`` of
    the four models, R^2 next to the paper's 0.90 / 0.89 / 0.89 / 0.75, and R^2 of the coupling torque
    alone (``tau - k_d1 q1``); the full run repeats the data set with four more noise seeds.
``force`` (Fig. 6)
    estimated, true and desired force for ``F_d`` = 0.5, 1, 1.5, 2 N, with the controller on the plant's
    (neo-Hookean) model and on the linear one (what the paper's hardware did).
``disturbance`` (Fig. 7)
    feedforward, feedback and no compensation on the simulated testbed, torque pulses on link 2.
``stability`` (Theorem 2)
    ``check_stability`` for the paper's finger gains: the printed and re-derived bounds, the verdict,
    the counterexample to the proof's ``Vdot <= 0``, and the numerical check of the closed loop.
``hil``
    the regulator on ``TestbedHardware-v0`` over dynamixel-sdk to the emulator, beside ``Testbed-v0``.
``rl``
    the committed agents under ``experiments/agents/<name>/`` beside the controllers; skipped, with the
    reason, when there is none or stable-baselines3 is not installed.

``--quick`` runs the same claims with fewer samples and shorter runs where that does not change what
is judged (the stability samples and basin, the hardware-in-the-loop episode, one identification data
set). ``--jobs N`` runs parts in N processes. Same seed, same numbers. Exit status 0 only when every
part ran. The claims and their tolerances are :mod:`softrigid.experiments.claims`. See
``docs/reproduce.md``.

The package: :mod:`.settings` (what each part runs with), one module per part, :mod:`.runner`
(:func:`reproduce`, the parts isolated in a process pool), :mod:`.summary` (``summary.md``).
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
