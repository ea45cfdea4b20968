"""What every run.yml must say about the install that wrote it (shared by the suites that check a
command's run record)."""

from __future__ import annotations

import pathlib
import subprocess
import sys

import numpy as np
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[2]


def head_commit() -> str | None:
    """HEAD of this checkout, computed independently of run_record; None when not a checkout."""
    if not (ROOT / ".git").exists():
        return None
    out = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True
    )
    return out.stdout.strip() if out.returncode == 0 else None


def assert_describes_this_install(record: dict) -> None:
    import gymnasium
    import numba
    import scipy

    versions = record["versions"]
    assert versions["numpy"] == np.__version__
    assert versions["gymnasium"] == gymnasium.__version__
    assert versions["scipy"] == scipy.__version__
    assert versions["numba"] == numba.__version__
    assert versions["pyyaml"] == yaml.__version__
    assert versions["softrigid"] == "0.1.0"
    assert versions["python"] == ".".join(map(str, sys.version_info[:3]))
    for optional, module in (("stable-baselines3", "stable_baselines3"), ("torch", "torch")):
        try:
            mod = __import__(module)
        except ImportError:
            assert optional not in versions
        else:
            assert versions[optional] == mod.__version__
    assert record["git_commit"] == head_commit()
    assert record["format"] == 1
    assert isinstance(record["duration_s"], float) and record["duration_s"] >= 0
