"""The project's build backend (pyproject.toml names it): setuptools, plus two things it lacks.

- Nothing is written into the source tree: a wheel (and its metadata) is built from a copy in a
  temporary folder, so no ``build/`` or ``*.egg-info`` is left behind; an editable install runs
  setuptools in place but skips its ``egg_info`` requirement probe (which is what writes there).
- The wheel carries the compiled kernels: its package is imported from a scratch install, the
  kernels are compiled there for numba's generic CPU and their cache files are added to the wheel
  as ``softrigid/envs/_kernel_cache/`` (``softrigid.envs.kernel_cache``; docs/models.md, "The first
  step on a fresh install"). ``--config-settings kernel-cache=no`` builds without them (a minute
  of CPU less; the wheel's users then compile on first use, as from a source checkout).
"""

from __future__ import annotations

import base64
import hashlib
import importlib.util
import os
import re
import shutil
import sys
import tempfile
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from setuptools import build_meta as _setuptools

ROOT = Path(__file__).resolve().parent.parent
# What the wheel is built from (the rest of the tree, tests, docs, benchmarks, is not packaged).
_SOURCES = (
    "pyproject.toml",
    "README.md",
    "LICENSE",
    "envs",
    "controllers",
    "hardware",
    "experiments",
)
_SKIP = shutil.ignore_patterns(
    "__pycache__", "*.pyc", "*.nbi", "*.nbc", "checkpoints", "_kernel_cache"
)
# The runtime dependencies the kernels' compile imports (their version ranges come from
# pyproject.toml's dependencies, so they are written once).
_COMPILE_NEEDS = ("numba", "numpy", "scipy", "gymnasium", "tomli")


def _wants_kernel_cache(config_settings: dict | None) -> bool:
    value = str((config_settings or {}).get("kernel-cache", "yes")).lower()
    if value not in ("yes", "no"):
        raise ValueError(f"kernel-cache={value!r} is not a choice; choose one of: yes, no")
    return value == "yes"


def _dependencies() -> list[str]:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    with open(ROOT / "pyproject.toml", "rb") as f:
        return list(tomllib.load(f)["project"]["dependencies"])


@contextmanager
def _copy_of_tree() -> Iterator[Path]:
    """A temporary copy of the packaged sources, as the working directory."""
    old = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="softrigid-build-") as tmp:
        copy = Path(tmp) / "src"
        copy.mkdir()
        for name in _SOURCES:
            src = ROOT / name
            if src.is_dir():
                shutil.copytree(src, copy / name, ignore=_SKIP)
            elif src.exists():
                shutil.copy2(src, copy / name)
        os.chdir(copy)
        try:
            yield copy
        finally:
            os.chdir(old)


# ---------------------------------------------------------------------------- PEP 517 hooks


def get_requires_for_build_wheel(config_settings: dict | None = None) -> list[str]:
    if not _wants_kernel_cache(config_settings):
        return []
    return [
        d for d in _dependencies() if re.match(r"[A-Za-z0-9_.-]+", d).group(0) in _COMPILE_NEEDS
    ]


def get_requires_for_build_sdist(config_settings: dict | None = None) -> list[str]:
    return []


def get_requires_for_build_editable(config_settings: dict | None = None) -> list[str]:
    return []  # setuptools' own probe would run egg_info in the source tree


def prepare_metadata_for_build_wheel(
    metadata_directory: str, config_settings: dict | None = None
) -> str:
    with _copy_of_tree():
        return _setuptools.prepare_metadata_for_build_wheel(metadata_directory, config_settings)


def build_sdist(sdist_directory: str, config_settings: dict | None = None) -> str:
    with _copy_of_tree():
        return _setuptools.build_sdist(sdist_directory, config_settings)


def build_wheel(
    wheel_directory: str, config_settings: dict | None = None, metadata_directory: str | None = None
) -> str:
    with _copy_of_tree():
        name = _setuptools.build_wheel(wheel_directory, None, metadata_directory)
    if _wants_kernel_cache(config_settings):
        _add_kernel_cache(Path(wheel_directory) / name)
    return name


prepare_metadata_for_build_editable = _setuptools.prepare_metadata_for_build_editable
build_editable = _setuptools.build_editable


# ---------------------------------------------------------------------------- the kernel cache


def _record_line(arcname: str, data: bytes) -> str:
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    return f"{arcname},sha256={digest},{len(data)}"


def _add_kernel_cache(wheel: Path) -> None:
    """Compile the kernels of the package in ``wheel`` for the generic CPU and add numba's cache
    files to it (and to its RECORD)."""
    with tempfile.TemporaryDirectory(prefix="softrigid-kernels-") as tmp:
        site, cache = Path(tmp) / "site", Path(tmp) / "cache"
        with zipfile.ZipFile(wheel) as zf:
            zf.extractall(site)
        # The scratch install's own kernel_cache.build (stdlib only at import, so it loads
        # without its package) compiles in a fresh interpreter, this backend's, which has the
        # compile's requirements.
        spec = importlib.util.spec_from_file_location(
            "_softrigid_kernel_cache", site / "softrigid" / "envs" / "kernel_cache.py"
        )
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        try:
            module.build(cache, python=sys.executable, pythonpath=str(site))
        except RuntimeError as exc:
            raise RuntimeError(
                f"{exc}\n(build with --config-settings kernel-cache=no to skip the kernels)"
            ) from exc
        files = sorted(cache.iterdir())
        rewritten = wheel.with_suffix(".tmp")
        with (
            zipfile.ZipFile(wheel) as old,
            zipfile.ZipFile(rewritten, "w", zipfile.ZIP_DEFLATED) as new,
        ):
            record_name = next(n for n in old.namelist() if n.endswith(".dist-info/RECORD"))
            record = old.read(record_name).decode().splitlines()
            for info in old.infolist():
                if info.filename != record_name:
                    new.writestr(info, old.read(info.filename))
            lines = [line for line in record if line and not line.startswith(record_name)]
            for path in files:
                arcname = f"softrigid/envs/_kernel_cache/{path.name}"
                data = path.read_bytes()
                new.writestr(arcname, data)
                lines.append(_record_line(arcname, data))
            lines.append(f"{record_name},,")
            new.writestr(record_name, "\n".join(lines) + "\n")
        os.replace(rewritten, wheel)
