"""``softrigid.envs.dispatch``'s compile note: a kernel numba must compile (not in its disk cache)
is said once, with the tree size, to whoever asked for it (the command line tools); the library
itself installs nothing (issue 20, probe 1 C2: 99 s without a word)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest


def fresh_size():
    """A new dispatcher of ``_kernels._size`` (the same function, no disk cache): its first call
    of each signature compiles whatever earlier tests of this process compiled."""
    from numba import njit
    from softrigid.envs import _kernels

    return njit(cache=False, error_model="numpy")(_kernels._size.py_func)


@pytest.fixture
def uncached_size():
    return fresh_size()


def test_a_compile_is_announced_once_with_the_tree_size(uncached_size):
    from softrigid.envs.dispatch import announce_compiles

    said: list[str] = []
    stop = announce_compiles(said.append)
    try:
        assert uncached_size(np.empty((0,) * 3), np.zeros(2, np.float32)) == 3
        assert uncached_size(np.empty((0,) * 4), np.zeros(2, np.float32)) == 4
    finally:
        stop()
    assert said == [
        "compiling the kernels for a 3-link tree (15-30 s on an idle machine, minutes under "
        "load; once: numba caches them)"
    ]
    uncached_size(np.empty((0,) * 5), np.zeros(2, np.float32))  # after stop(): nothing more
    assert len(said) == 1


def test_a_compile_of_a_large_tree_and_of_other_code_is_said_or_not(uncached_size):
    from numba import njit
    from softrigid.envs.dispatch import announce_compiles

    said: list[str] = []
    stop = announce_compiles(said.append)
    try:
        njit(lambda x: x + 1)(1.5)  # not a softrigid kernel: not ours to announce
        assert said == []
        uncached_size(np.empty(()), np.zeros(2, np.int16))  # untagged: above MAX_UNROLLED
    finally:
        stop()
    assert said == ["compiling the kernels for a tree of more than 8 links (15-30 s on an idle "
                    "machine, minutes under load; once: numba caches them)"]  # fmt: skip


def test_the_library_installs_no_note():
    """Importing the envs and stepping one registers no compile listener (a program stays
    quiet)."""
    code = (
        "import gymnasium as gym, numpy as np, softrigid.envs\n"
        "from numba.core import event\n"
        "env = gym.make('softrigid/Testbed-v0'); env.reset(seed=0); env.step(np.zeros(1))\n"
        "print(len(event._registered['numba:compile']))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "0"
    assert "compiling" not in out.stderr
