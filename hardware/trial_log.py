"""The trial log: its columns, the writer and the reader, in one place (docs/identification.md).

A trial log is a CSV file with a header row and one row per sample. Columns, in this order:
``t`` s, ``q1`` rad, ``q2`` rad, ``dq1`` rad/s, ``dq2`` rad/s, ``tau`` N m (on link 1),
``held`` 0/1 (link 2 clamped), ``trial`` integer, then any extra columns (``softrigid collect``
adds ``set_point`` rad). The hardware env, the simulator (``softrigid collect``) and
``softrigid identify`` all use it.

- :class:`TrialLog` writes it, each row straight to the file, so a crash loses at most the row being
  written, and a failed write (a full disk) leaves whole rows only; floats are written as the
  shortest text that reads back to the same float.
- :func:`load_trials` reads it into a :class:`TrialData` of arrays; a file it cannot use raises
  :class:`TrialLogError` naming the file, row and column.
"""

from __future__ import annotations

import csv
import io
import math
import os
import pathlib
import re
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["COLUMNS", "TrialLog", "TrialData", "TrialLogError", "load_trials"]

COLUMNS = ("t", "q1", "q2", "dq1", "dq2", "tau", "held", "trial")
#: Extra columns read (as finite numbers) when a log has them: ``set_point`` rad (collect's).
OPTIONAL_COLUMNS = ("set_point",)


class TrialLogError(ValueError):
    """A trial log that cannot be read, and why (file, row, column)."""


class TrialLog:
    """Append rows to a trial-log CSV; the header is written on open. ``exclusive=True`` refuses
    (``FileExistsError``) a file that exists instead of overwriting it.

    Each row goes to the file in one write at its known end, so the file always holds whole rows:
    a write that fails (a full disk) is cut back to the last whole row before the ``OSError`` is
    raised, and ``rows`` counts the rows the file holds."""

    def __init__(
        self,
        path: str | pathlib.Path,
        extra_columns: tuple[str, ...] = (),
        *,
        exclusive: bool = False,
    ) -> None:
        self.path = pathlib.Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.columns = COLUMNS + tuple(extra_columns)
        # exclusive: create the file or fail (FileExistsError), never overwrite one, even when
        # another process makes the same name at the same moment
        flags = os.O_WRONLY | os.O_CREAT | (os.O_EXCL if exclusive else os.O_TRUNC)
        self._fd = os.open(self.path, flags, 0o666)
        self._size = 0  # bytes of whole rows (the header included)
        self._closed = False
        self.rows = 0
        try:
            self._append(self.columns)
        except OSError:
            self.close()
            raise

    def write(self, **values: Any) -> None:
        """One sample; every standard column is required, extras default to empty."""
        missing = [c for c in COLUMNS if c not in values]
        if missing:
            raise ValueError(f"trial log row misses {', '.join(missing)}")
        self._append([_fmt(values.get(c, "")) for c in self.columns])
        self.rows += 1

    def _append(self, cells: Any) -> None:
        if self._closed:
            raise ValueError(f"trial log {self.path} is closed")
        line = io.StringIO()
        csv.writer(line).writerow(cells)
        data = line.getvalue().encode("utf-8")
        done = 0
        try:
            while done < len(data):
                done += os.pwrite(self._fd, data[done:], self._size + done)
        except OSError:
            try:  # cut a torn row: the file keeps whole rows only (cutting needs no space)
                os.ftruncate(self._fd, self._size)
            except OSError:
                pass
            raise
        self._size += len(data)

    @property
    def closed(self) -> bool:
        """True once the file is closed (read-only)."""
        return self._closed

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            os.close(self._fd)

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


@dataclass(frozen=True)
class TrialData:
    """The standard columns of a trial log, as arrays of shape (N,) in the units of ``COLUMNS``:
    floats (``held`` 0.0 or 1.0), and ``trial`` int64 (ids read exactly); ``path`` the file read."""

    path: str
    t: NDArray
    q1: NDArray
    q2: NDArray
    dq1: NDArray
    dq2: NDArray
    tau: NDArray
    held: NDArray
    trial: NDArray
    #: rad, the ``set_point`` column ``softrigid collect`` adds (one per trial), or None without one
    set_point: NDArray | None = None

    def __len__(self) -> int:
        return len(self.t)

    def select(self, mask: NDArray) -> TrialData:
        """The samples where ``mask`` (bool (N,), or indices) selects."""
        set_point = None if self.set_point is None else self.set_point[mask]
        return TrialData(self.path, *(getattr(self, c)[mask] for c in COLUMNS), set_point)


def _number(cell: str | None) -> float | None:
    """The float of a CSV cell, or None when it is not a number. Python's ``float`` also reads
    ``1_000`` (a digit separator of Python source, not of a CSV file): refused here."""
    if cell is None or "_" in cell:
        return None
    try:
        return float(cell)
    except ValueError:
        return None


#: trial ids are read as int64: a larger one could not be told from its neighbours
_TRIAL_MAX = 2**63 - 1


def _trial_id(cell: str | None, where: str) -> int:
    """The trial id of a ``trial`` cell: an integer, read exactly (``17``, or ``17.0`` as a
    spreadsheet writes it); as a float, ids above 2**53 would merge (1e21 and 1e21 + 1)."""
    text = (cell or "").strip()
    expected = "expected a whole number (the trial's id)"
    if re.fullmatch(r"[+-]?[0-9]+", text):
        value = int(text)
    else:
        v = _number(cell)
        if v is None or not math.isfinite(v):
            shown = "<missing>" if cell is None else cell
            raise TrialLogError(f"{where}: {shown!r} is not a number; {expected}")
        if not v.is_integer():
            raise TrialLogError(f"{where}: {expected}, got {cell!r}")
        if abs(v) > 2**53:
            raise TrialLogError(
                f"{where}: {cell!r} is a float beyond 2**53, where neighbouring whole numbers "
                "cannot be told apart; write the trial id as an integer (digits only)"
            )
        value = int(v)
    if abs(value) > _TRIAL_MAX:
        raise TrialLogError(
            f"{where}: trial id {cell!r} is beyond the ids a trial log holds (|id| < 2**63)"
        )
    return value


def load_trials(path: str | pathlib.Path) -> TrialData:
    """Read a trial-log CSV; extra columns are allowed and ignored, but for
    :data:`OPTIONAL_COLUMNS` (``set_point``), read as numbers into :class:`TrialData`.

    Raises :class:`TrialLogError` (a ``ValueError``) naming the file, row and column when the file
    is missing or empty, lacks a standard column or names a column twice, or holds a cell that is
    not a finite number (``1_000`` is not one: a CSV has no digit separators; ``held`` must be 0
    or 1, ``trial`` a whole number, read as an integer). Blank rows are skipped.
    """
    path = pathlib.Path(path)
    try:
        f = open(path, newline="")  # noqa: SIM115
    except OSError as err:
        raise TrialLogError(f"cannot read trial log {path}: {err.strerror or err}") from err
    with f:
        reader = csv.reader(f)
        try:
            header = next(reader)
        except StopIteration:
            raise TrialLogError(
                f"{path} is empty; expected a header row {','.join(COLUMNS)}"
            ) from None
        header = [h.strip() for h in header]
        twice = sorted({h for h in header if h and header.count(h) > 1})
        if twice:
            # which of the two is the data? reading either would be a guess
            where = "; ".join(
                f"{c} in columns {', '.join(str(i + 1) for i, h in enumerate(header) if h == c)}"
                for c in twice
            )
            raise TrialLogError(
                f"{path}, row 1 (the header): column(s) named more than once: {where}; a trial "
                "log names each column once"
            )
        missing = [c for c in COLUMNS if c not in header]
        if missing:
            raise TrialLogError(
                f"{path}: missing column(s) {', '.join(missing)}; a trial log needs {', '.join(COLUMNS)} (extra columns are allowed)"
            )
        # the optional columns identify checks (a set point is one per trial) are read as numbers
        read = COLUMNS + tuple(c for c in OPTIONAL_COLUMNS if c in header)
        index = {c: header.index(c) for c in read}
        values: dict[str, list[Any]] = {c: [] for c in read}
        for row_number, row in enumerate(reader, start=2):
            if not row or all(not cell.strip() for cell in row):
                continue
            for c in read:
                cell = row[index[c]] if index[c] < len(row) else None
                where = f"{path}, row {row_number}, column {c}"
                if c == "trial":
                    values[c].append(_trial_id(cell, where))
                    continue
                v = _number(cell)
                if v is None:
                    shown = "<missing>" if cell is None else cell
                    raise TrialLogError(f"{where}: {shown!r} is not a number")
                if not math.isfinite(v):
                    raise TrialLogError(f"{where}: {v} is not finite")
                if c == "held" and v not in (0.0, 1.0):
                    raise TrialLogError(f"{where}: expected 0 or 1, got {cell!r}")
                values[c].append(v)
    data = {c: np.array(v, dtype=np.float64) for c, v in values.items() if c != "trial"}
    data["trial"] = np.array(values["trial"], dtype=np.int64)
    return TrialData(str(path), *(data[c] for c in COLUMNS), data.get("set_point"))
