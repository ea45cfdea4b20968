"""One module per ``softrigid`` command (the list: :data:`softrigid.experiments.cli.COMMANDS`).

Each module declares the command's options once, ``add_arguments(parser)``, and does its work,
``run(args) -> int`` (0 when done, 1 when a check it ran failed); it raises
:class:`~softrigid.experiments.checks.UsageError` (or ``ValueError``) for input it refuses and never
turns an error into an exit status itself: :func:`softrigid.experiments.cli.main` alone does that
(usage error: one line and status 2; a failed check: 1; Ctrl-C: 130). What a command computes lives in
the module of the same job one level up (``experiments/evaluate.py`` for ``commands/evaluate.py``).
"""
