"""The compiled kernels shipped in the wheel, so that no user waits for a compiler on a first step.

The wheel's build (``.ci/build_backend.py``) runs :func:`~softrigid.envs.warm_up.warm_up` once with
numba's portable CPU target (``NUMBA_CPU_NAME=generic``: code that runs on every CPU of the
architecture) and ships numba's cache files of :mod:`~softrigid.envs._kernels` in
``softrigid/envs/_kernel_cache/`` with a manifest of what built them (:func:`build`). On import,
:func:`seed` copies those entries into numba's own cache for this machine (wherever numba looks:
``NUMBA_CACHE_DIR``, the package's ``__pycache__`` or the user's cache), re-keyed for this CPU,
when numba, Python and the architecture are those of the build and the installed ``_kernels.py``
is the one compiled (numba checks its content hash). Anything else, and numba compiles as it
always did. Why this design and what it costs: docs/models.md, "The first step on a fresh install".
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path
from typing import Any

__all__ = ["SHIPPED_DIR", "MANIFEST", "build", "seed", "kernel_dispatchers"]

# Only the wheel has this folder; a source checkout (an editable install) compiles as before.
SHIPPED_DIR = Path(__file__).with_name("_kernel_cache")
MANIFEST = "manifest.json"
_PREFIX = "_kernels."  # numba names a function's cache files "<module>.<qualname>-<line>.pyXY"


def _python_tag() -> str:
    return f"py{sys.version_info[0]}{sys.version_info[1]}"


def kernel_dispatchers() -> list[Any]:
    """Every cached numba dispatcher of ``_kernels`` (``@njit(cache=True)``), in name order."""
    from . import _kernels

    found = []
    for name in sorted(vars(_kernels)):
        obj = getattr(_kernels, name)
        if getattr(obj, "_cache", None) is not None and hasattr(obj._cache, "_cache_file"):
            found.append(obj)
    return found


def build(dest: str | os.PathLike, *, python: str = sys.executable, pythonpath: str = "") -> int:
    """Compile every kernel :func:`warm_up` reaches for numba's generic CPU, in a fresh process
    whose numba cache is an empty folder, and copy ``_kernels``' cache files and a manifest into
    ``dest``. ``python`` (the interpreter) and ``pythonpath`` (where it finds ``softrigid``) say
    which installation is compiled. Returns the number of files copied; raises RuntimeError
    when the compile fails."""
    import tempfile

    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="softrigid-kernel-cache-") as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp, NUMBA_CPU_NAME="generic")
        env.pop("NUMBA_CPU_FEATURES", None)  # generic means no optional ISA features
        env.pop("NUMBA_DISABLE_JIT", None)
        if pythonpath:
            env["PYTHONPATH"] = os.pathsep.join(filter(None, [pythonpath, env.get("PYTHONPATH")]))
        script = (
            "import json, sys, llvmlite.binding as ll, numba\n"
            "import softrigid.envs as se\n"
            "from softrigid.envs import _kernels\n"
            "se.warm_up()\n"
            "json.dump({'numba': numba.__version__, 'python': 'py%d%d' % sys.version_info[:2],"
            " 'triple': ll.get_process_triple(), 'cpu': numba.config.CPU_NAME,"
            " 'source': _kernels.__file__}, sys.stdout)\n"
        )
        done = subprocess.run(
            [python, "-c", script], env=env, capture_output=True, text=True, check=False
        )
        if done.returncode != 0:
            raise RuntimeError(f"compiling the kernels for the wheel failed:\n{done.stderr}")
        manifest = json.loads(done.stdout.strip().splitlines()[-1])
        copied = 0
        for path in sorted(Path(tmp).rglob(_PREFIX + "*")):
            if path.suffix in (".nbi", ".nbc"):
                shutil.copy2(path, dest / path.name)
                copied += 1
        if copied == 0:
            raise RuntimeError(f"compiling the kernels wrote no cache files under {tmp}")
        del manifest["source"]
        (dest / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
    return copied


def _manifest_matches(manifest: dict) -> bool:
    import llvmlite.binding as ll
    import numba

    return (
        manifest.get("numba") == numba.__version__
        and manifest.get("python") == _python_tag()
        and manifest.get("triple") == ll.get_process_triple()
    )


def seed(shipped: str | os.PathLike = SHIPPED_DIR) -> int:
    """Copy the shipped kernels into numba's cache for this process's CPU, once: entries the
    cache already holds are left alone. Returns the number of entries added (0 when nothing is
    shipped, nothing matches this machine, or all are there already). Never raises: a cache that
    cannot be seeded only means numba compiles on first use, as without a wheel.
    ``SOFTRIGID_SHIPPED_KERNELS=0`` in the environment turns it off."""
    if os.environ.get("SOFTRIGID_SHIPPED_KERNELS", "1") == "0":
        return 0  # asked for numba's own compile for this CPU (a benchmark's reference)
    shipped = Path(shipped)
    try:
        manifest = json.loads((shipped / MANIFEST).read_text())
    except (OSError, ValueError):
        return 0
    try:
        if not _manifest_matches(manifest):
            return 0
        return _seed(shipped)
    except Exception as exc:  # a numba whose cache layout changed: compile as usual
        warnings.warn(
            f"softrigid: the shipped compiled kernels were not used ({exc!r}); numba compiles "
            "them on first use instead",
            RuntimeWarning,
            stacklevel=2,
        )
        return 0


def _seed(shipped: Path) -> int:
    from numba.core.caching import IndexDataCacheFile

    added = 0
    magic = None
    for disp in kernel_dispatchers():
        target = disp._cache._cache_file  # numba's own index for this function on this machine
        source = shipped / target._index_name
        if not source.exists():
            continue
        base = target._index_name[: -len(".nbi")]
        # The shipped index is read with this installation's source stamp: a _kernels.py that is
        # not the one compiled (an edited copy) gives an empty index, and nothing is copied.
        theirs = IndexDataCacheFile(str(shipped), base, target._source_stamp)._load_index()
        if not theirs:
            continue
        ours = target._load_index()
        if magic is None:
            # This CPU's (triple, name, features): the key numba looks entries up by. The shipped
            # code is the generic CPU's, which runs on this one, so it is filed under this key.
            magic = disp.targetctx.codegen().magic_tuple()
        names = set(ours.values())
        changed = False
        for (sig, _their_magic, hashes), data_name in theirs.items():
            key = (sig, magic, hashes)
            if key in ours:
                continue
            number = 1
            while target._data_name(number) in names:
                number += 1
            name = target._data_name(number)
            disp._cache._impl.locator.ensure_cache_path()
            with target._open_for_write(target._data_path(name)) as f:
                f.write((shipped / data_name).read_bytes())
            ours[key] = name
            names.add(name)
            added += 1
            changed = True
        if changed:
            target._save_index(ours)
    return added
