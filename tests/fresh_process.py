"""Python code run in a fresh interpreter, for the tests whose subject is what a new process does
(this one has imported and compiled whatever earlier tests ran): its stdout, once it exited 0."""

from __future__ import annotations

import subprocess
import sys


def run_python(code: str, *, env: dict[str, str] | None = None, timeout: float = 300) -> str:
    """Run ``python -c code`` (with ``env`` as its environment when given) and return its stdout;
    fail the test with its stderr when it exits with another status than 0."""
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=timeout
    )
    assert out.returncode == 0, out.stderr
    return out.stdout
