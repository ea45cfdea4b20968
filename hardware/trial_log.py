"""The trial log (SPEC section 6): one CSV row per sample, flushed as it is written.

Columns: ``t`` s, ``q1`` rad, ``q2`` rad, ``dq1`` rad/s, ``dq2`` rad/s, ``tau`` N m (on link 1),
``held`` 0/1 (link 2 clamped), ``trial`` integer, then any extra columns. The hardware env, the
simulator (``softrigid collect``) and ``softrigid identify`` all use it. A crash loses at most the row
being written.
"""

from __future__ import annotations

import csv
import pathlib
from typing import Any

import numpy as np

__all__ = ["TrialLog", "COLUMNS"]

COLUMNS = ("t", "q1", "q2", "dq1", "dq2", "tau", "held", "trial")


class TrialLog:
    """Append rows to a trial-log CSV; the header is written on open."""

    def __init__(self, path: str | pathlib.Path, extra_columns: tuple[str, ...] = ()) -> None:
        self.path = pathlib.Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.columns = COLUMNS + tuple(extra_columns)
        self._file = open(self.path, "w", newline="")  # noqa: SIM115 - kept open for the run
        self._writer = csv.writer(self._file)
        self._writer.writerow(self.columns)
        self._file.flush()
        self.rows = 0

    def write(self, **values: Any) -> None:
        """One sample; every standard column is required, extras default to empty."""
        missing = [c for c in COLUMNS if c not in values]
        if missing:
            raise ValueError(f"trial log row misses {', '.join(missing)}")
        self._writer.writerow([_fmt(values.get(c, "")) for c in self.columns])
        self._file.flush()
        self.rows += 1

    def close(self) -> None:
        if not self._file.closed:
            self._file.flush()
            self._file.close()

    def __enter__(self) -> TrialLog:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _fmt(value: Any) -> str:
    if isinstance(value, (bool, np.bool_)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))  # shortest text that reads back to the same float
    if isinstance(value, np.integer):
        return str(int(value))
    return str(value)
