"""experiments/output_folder.py: a run's folder is written file by file, each whole or not at all,
run.yml last; a failed write leaves nothing that looks finished and says what was kept."""

from __future__ import annotations

import errno

import pytest
from softrigid.experiments.output_folder import OutputFolder, OutputWriteError

EXPECTED = ["table.txt", "the plots", "run.yml"]


def _full_disk(path) -> None:
    path.write_text("half a fi")  # what a write that runs out of space leaves behind
    raise OSError(errno.ENOSPC, "No space left on device")


def _record(folder):
    path = folder / "run.yml"
    path.write_text("format: 1\n")
    return path


def _write(path):
    path.write_text("png")
    return path


def test_a_finished_run_holds_its_files_and_its_record_and_nothing_temporary(tmp_path):
    folder = tmp_path / "run"
    with OutputFolder(folder, "evaluate", EXPECTED) as out:
        out.text("table.txt", "a table\n")
        plots = out.files("the plots", lambda tmp: [_write(tmp / "a.png"), _write(tmp / "b.png")])
        out.record(lambda: _record(folder))
    assert sorted(p.name for p in folder.iterdir()) == ["a.png", "b.png", "run.yml", "table.txt"]
    assert plots == [folder / "a.png", folder / "b.png"]
    assert (folder / "table.txt").read_text() == "a table\n"
    assert [p.name for p in out.complete] == ["table.txt", "a.png", "b.png", "run.yml"]


def test_a_full_disk_leaves_the_complete_files_and_names_what_is_missing(tmp_path):
    folder = tmp_path / "run"
    with pytest.raises(OutputWriteError) as err:
        with OutputFolder(folder, "evaluate", EXPECTED) as out:
            out.text("table.txt", "a table\n")
            out.file("plot.png", _full_disk)
    e = err.value
    assert e.errno == errno.ENOSPC
    assert e.complete == ["table.txt"]
    assert e.missing == ["plot.png", "the plots", "run.yml"]
    message = str(e)
    assert message.startswith(f"evaluate could not finish writing {folder}: No space left")
    assert "while writing plot.png; complete and kept: table.txt" in message
    assert "without run.yml the folder is not a finished run" in message
    # no half file, no temporary file, no record: the folder does not look finished
    assert sorted(p.name for p in folder.iterdir()) == ["table.txt"]


def test_a_folder_this_run_created_and_left_empty_is_removed(tmp_path):
    folder = tmp_path / "new"
    with pytest.raises(OutputWriteError, match=f"nothing was kept, and {folder} was removed"):
        with OutputFolder(folder, "identify", EXPECTED) as out:
            out.file("table.txt", _full_disk)
    assert not folder.exists()


def test_an_earlier_runs_record_goes_first_and_the_error_says_so(tmp_path):
    (tmp_path / "run.yml").write_text("format: 1\ncommand: evaluate\n")
    (tmp_path / "table.txt").write_text("the earlier table\n")
    with pytest.raises(OutputWriteError) as err:
        with OutputFolder(tmp_path, "evaluate", EXPECTED) as out:
            out.files("the plots", lambda tmp: [_full_disk(tmp / "a.png")])
    assert "nothing of this run was kept" in str(err.value)
    assert "the earlier run's run.yml was removed, its files being replaced" in str(err.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.txt"]  # no temporary folder


def test_an_error_that_is_not_a_write_passes_through_after_the_clean_up(tmp_path):
    folder = tmp_path / "run"
    with pytest.raises(KeyError):
        with OutputFolder(folder, "evaluate", EXPECTED) as out:
            out.text("table.txt", "")  # an empty file holds nothing: removed on failure
            raise KeyError("a bug")
    assert not folder.exists()
