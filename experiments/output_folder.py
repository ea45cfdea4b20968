"""Writing a run's output folder so that a failed write (a full disk, a quota) leaves nothing that
looks finished: each file appears whole or not at all, the run record ``run.yml`` last, and an
error names what is complete and what is not.

:class:`OutputFolder` is used by ``evaluate`` and ``identify`` (``DIR/run.yml`` is the mark of a
finished run, docs/evaluation.md): an earlier run's ``run.yml`` in the folder is removed first,
every file goes through a temporary name in the folder and a rename, so a write that fails
leaves no half file; when one fails, the temporary files and any
empty file are removed, the folder too when this run created it and nothing is left, and an
:class:`OutputWriteError` says which files are complete (kept) and which were not written.
"""

from __future__ import annotations

import os
import pathlib
import shutil
import tempfile
from collections.abc import Callable, Iterable
from types import TracebackType
from typing import Any

__all__ = ["OutputFolder", "OutputWriteError"]


class OutputWriteError(RuntimeError):
    """An output folder that could not be written completely; the message says what was kept.
    ``errno`` is the failed write's (``errno.ENOSPC`` on a full disk), ``complete`` the files
    kept whole, ``missing`` what was not written."""

    def __init__(
        self, message: str, errno: int | None, complete: list[str], missing: list[str]
    ) -> None:
        super().__init__(message)
        self.errno = errno
        self.complete = complete
        self.missing = missing


class OutputFolder:
    """The output folder ``folder`` of one run of ``command``, written file by file.

    Use it as a context manager; inside, :meth:`text` writes one file, :meth:`files` lets a
    function write several (plots) into a temporary folder and moves them in, and :meth:`record`
    writes the run record. ``expected`` names what the run writes, in order, for the error
    message (``"the plots"``, ``"run.yml"``): those not written when a write fails are listed as
    not written."""

    def __init__(self, folder: str | os.PathLike[str], command: str, expected: Iterable[str]):
        self.folder = pathlib.Path(folder)
        self.command = command
        self.expected = list(expected)
        self.complete: list[pathlib.Path] = []
        self._done: set[str] = set()
        self._created = not self.folder.exists()
        self._step = ""
        self._temporary: list[pathlib.Path] = []
        self._replaced_record = False

    def __enter__(self) -> OutputFolder:
        self.folder.mkdir(parents=True, exist_ok=True)
        # writing into a folder of an earlier run (--force): its record stops describing the
        # folder with the first file replaced, so it goes first; this run's comes last
        old_record = self.folder / "run.yml"
        self._replaced_record = old_record.is_file()
        if self._replaced_record:
            old_record.unlink()
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        err: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if err is None:
            return
        self._clean_up()
        if isinstance(err, OSError):
            raise self._error(err) from err

    # ------------------------------------------------------------------------------ writing
    def text(self, name: str, text: str) -> pathlib.Path:
        """Write ``text`` to ``folder/name`` through a temporary file and a rename."""
        path = self.folder / name

        def write(tmp: pathlib.Path) -> None:
            tmp.write_text(text)

        return self._atomic(name, path, write)

    def file(self, name: str, write: Callable[[pathlib.Path], Any]) -> pathlib.Path:
        """``write(path)`` writes ``folder/name``, called on a temporary path that is renamed."""
        return self._atomic(name, self.folder / name, write)

    def files(
        self, what: str, write: Callable[[pathlib.Path], Iterable[pathlib.Path]]
    ) -> list[pathlib.Path]:
        """``write(tmp_folder)`` writes files into a temporary folder and returns them; they are
        moved into the folder when it returns (all of them, or none when it fails)."""
        self._step = what
        tmp = pathlib.Path(tempfile.mkdtemp(prefix=f".{self.command}-", dir=self.folder))
        self._temporary.append(tmp)
        made = [pathlib.Path(p) for p in write(tmp)]
        out = []
        for p in made:
            target = self.folder / p.name
            os.replace(p, target)
            self.complete.append(target)
            out.append(target)
        shutil.rmtree(tmp, ignore_errors=True)
        self._temporary.remove(tmp)
        self._done.add(what)
        return out

    def whole(self, name: str, write: Callable[[], Any]) -> pathlib.Path:
        """``write()`` writes ``folder/name`` itself, whole or not at all (through a temporary
        file and a rename, as ``experiments.checks.atomic_write_text``)."""
        self._step = name
        write()
        path = self.folder / name
        self.complete.append(path)
        self._done.add(name)
        return path

    def record(self, write: Callable[[], pathlib.Path]) -> pathlib.Path:
        """Write the run record with ``write()`` (``experiments.run_record.write_run_record``,
        which writes ``run.yml.tmp`` and renames it), last."""
        self._step = "run.yml"
        self._temporary.append(self.folder / "run.yml.tmp")
        path = write()
        self.complete.append(path)
        self._done.add("run.yml")
        return path

    def _atomic(
        self, name: str, path: pathlib.Path, write: Callable[[pathlib.Path], Any]
    ) -> pathlib.Path:
        self._step = name
        # the suffix kept last: a writer may choose the format by it (matplotlib's savefig)
        tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
        self._temporary.append(tmp)
        write(tmp)
        os.replace(tmp, path)
        self._temporary.remove(tmp)
        self.complete.append(path)
        self._done.add(name)
        return path

    # ------------------------------------------------------------------------------ failure
    def _clean_up(self) -> None:
        """Remove what holds nothing: temporary files and folders, empty files, and the folder
        itself when this run created it and left nothing in it."""
        for tmp in self._temporary:
            if tmp.is_dir():
                shutil.rmtree(tmp, ignore_errors=True)
            else:
                tmp.unlink(missing_ok=True)
        for path in list(self.complete):
            try:
                empty = path.stat().st_size == 0
            except OSError:
                empty = True
            if empty:
                path.unlink(missing_ok=True)
                self.complete.remove(path)
        if self._created:
            try:
                self.folder.rmdir()  # only when empty
            except OSError:
                pass

    def _error(self, err: OSError) -> OutputWriteError:
        why = err.strerror or str(err)
        complete = [p.name for p in self.complete]
        missing = [name for name in self.expected if name not in self._done]
        if self._step and self._step not in missing and self._step not in self._done:
            missing.insert(0, self._step)
        if complete:
            kept = f"complete and kept: {', '.join(complete)}"
        elif self._created:
            kept = f"nothing was kept, and {self.folder} was removed"
        else:
            kept = "nothing of this run was kept"
        message = (
            f"{self.command} could not finish writing {self.folder}: {why} while writing "
            f"{self._step or 'the outputs'}; {kept}; not written: {', '.join(missing) or '-'}"
        )
        notes = []
        if "run.yml" in missing and (complete or self._replaced_record):
            notes.append("without run.yml the folder is not a finished run")
        if self._replaced_record:
            notes.append("the earlier run's run.yml was removed, its files being replaced")
        if notes:
            message += f" ({'; '.join(notes)})"
        return OutputWriteError(message, err.errno, complete, missing)
