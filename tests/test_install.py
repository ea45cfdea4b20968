"""Cross-cutting: what a user installs: the wheel's contents, a build that leaves the source tree alone, the top
package's lazy registration, and the shipped kernels filed in numba's cache (envs/kernel_cache.py).

The kernel-cache tests compile the kernels for numba's generic CPU once (a minute of CPU), unless
``SOFTRIGID_KERNEL_CACHE_DIR`` names a folder that ``kernel_cache.build`` filled (``.ci/run`` does).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from softrigid.envs import dispatch
from tolerances import SAME_FORMULA

# its module-scoped fixture is built once: pytest-xdist's loadgroup keeps the file on one worker
pytestmark = pytest.mark.xdist_group("install")

ROOT = Path(__file__).resolve().parent.parent
# Where tools keep their own state; anything else new after a build is the build's doing.
_NOT_SOURCE = {
    ".git",
    ".venv",
    "__pycache__",
    ".pytest_cache",
    ".ruff_cache",
    ".hypothesis",
    "runs",
}


def _tree() -> set[str]:
    paths = set()
    for dirpath, dirnames, filenames in os.walk(ROOT):
        dirnames[:] = [d for d in dirnames if d not in _NOT_SOURCE]
        rel = Path(dirpath).relative_to(ROOT)
        paths.update(str(rel / name) for name in dirnames + filenames)
    return paths


def _run(code: str, *args: str, env: dict | None = None, cwd: Path | None = None) -> str:
    done = subprocess.run(
        [sys.executable, "-c", code, *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        check=False,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> tuple[Path, list[str]]:
    """The wheel without the compiled kernels (their build is the kernel_cache tests' part), and
    the paths the build added to the source tree."""
    out = tmp_path_factory.mktemp("wheel")
    before = _tree()
    done = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(out), str(ROOT)]
        + ["--config-settings", "kernel-cache=no"],
        capture_output=True,
        text=True,
        check=False,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    new_paths = sorted(_tree() - before)
    (path,) = out.glob("softrigid-*.whl")
    return path, new_paths


#: where a build would write into the tree: setuptools' build/ and dist/, an egg-info, or the
#: package folders (a compiled kernel cache); tests running beside this one (pytest-xdist) may
#: write elsewhere in the tree (a command's default runs/ folder), which is not the build's doing
_PACKAGE_DIRS = ("envs", "controllers", "hardware", "experiments", "build", "dist")


def test_the_build_writes_nothing_into_the_source_tree(built):
    wheel, new_paths = built
    assert wheel.exists()
    by_build = [p for p in new_paths if Path(p).parts[0] in _PACKAGE_DIRS or ".egg-info" in p]
    assert by_build == []  # no build/, no *.egg-info, nothing in the packages


def test_the_wheel_holds_what_a_user_runs(built):
    names = set(zipfile.ZipFile(built[0]).namelist())
    assert "softrigid/__init__.py" in names
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    agents = ROOT / "experiments" / "agents"
    expected = [
        f"softrigid/experiments/agents/{path.relative_to(agents)}"
        for path in sorted(agents.rglob("*"))
        if path.is_file() and "checkpoints" not in path.parts and "__pycache__" not in path.parts
    ]
    assert len([n for n in expected if n.endswith(".zip")]) >= 3  # the committed agents
    for folder in ("sweeps", "config", "commands"):
        for path in sorted((ROOT / "experiments" / folder).glob("*.*")):
            if path.suffix in (".yml", ".py"):
                expected.append(f"softrigid/experiments/{folder}/{path.name}")
    expected += [
        f"softrigid/envs/data/{p.name}" for p in sorted((ROOT / "envs" / "data").glob("*"))
    ]
    missing = [n for n in expected if n not in names]
    assert missing == [], f"the wheel misses {missing}"
    # the intermediate checkpoints of a training run are not committed and not shipped
    assert not [n for n in names if "/checkpoints/" in n]
    # built without the kernels (kernel-cache=no): none shipped
    assert not [n for n in names if "_kernel_cache" in n]


def test_import_softrigid_registers_the_ids_without_torch_or_the_hardware_stack():
    out = _run(
        "import json, sys, softrigid\n"
        "from gymnasium.envs.registration import registry\n"
        "ids = [i for i in registry if i.startswith('softrigid/')]\n"
        "heavy = sorted(m for m in ('torch', 'numba', 'scipy', 'serial', 'dynamixel_sdk',"
        " 'softrigid.envs', 'softrigid.hardware', 'softrigid.experiments') if m in sys.modules)\n"
        "import importlib.metadata, gymnasium as gym\n"
        "env = gym.make('softrigid/Finger-v0')\n"
        "env.reset(seed=0)\n"
        "print(json.dumps({'ids': ids, 'heavy': heavy, 'version': softrigid.__version__,"
        " 'dist': importlib.metadata.version('softrigid'), 'env': type(env.unwrapped).__name__}))"
    )
    got = json.loads(out.splitlines()[-1])
    assert set(got["ids"]) == {
        "softrigid/Finger-v0",
        "softrigid/Flipper-v0",
        "softrigid/Testbed-v0",
        "softrigid/TestbedForce-v0",
        "softrigid/TestbedHardware-v0",
    }
    assert got["heavy"] == []
    assert got["version"] == got["dist"]
    assert got["env"] == "FingerEnv"


# ------------------------------------------------------------------------- the shipped kernels


@pytest.fixture(scope="module")
def generic_cache(tmp_path_factory) -> Path:
    given = os.environ.get("SOFTRIGID_KERNEL_CACHE_DIR")
    if given and (Path(given) / "manifest.json").exists():
        return Path(given)
    from softrigid.envs import kernel_cache

    out = tmp_path_factory.mktemp("kernel-cache")
    kernel_cache.build(out)
    return out


_FIRST_STEPS = """
import json, sys
import gymnasium as gym, numpy as np
from softrigid.envs import kernel_cache
added = kernel_cache.seed(sys.argv[1])
obs = {}
for env_id in ("softrigid/Finger-v0", "softrigid/Testbed-v0", "softrigid/Flipper-v0"):
    env = gym.make(env_id)
    env.reset(seed=0)
    for _ in range(20):
        o = env.step(np.full(env.action_space.shape, 0.1))[0]
    obs[env_id] = o.tolist()
compiled = sum(sum(d.stats.cache_misses.values()) for d in kernel_cache.kernel_dispatchers())
print(json.dumps({"added": added, "compiled": compiled, "again": kernel_cache.seed(sys.argv[1]),
                  "obs": obs}))
"""


def test_shipped_kernels_are_filed_in_numbas_cache_and_nothing_compiles(
    generic_cache, tmp_path, monkeypatch
):
    manifest = json.loads((generic_cache / "manifest.json").read_text())
    assert manifest["cpu"] == "generic"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "empty"))
    env.pop("SOFTRIGID_SHIPPED_KERNELS", None)
    got = json.loads(_run(_FIRST_STEPS, str(generic_cache), env=env, cwd=tmp_path).splitlines()[-1])
    assert got["added"] > 0
    assert got["compiled"] == 0  # every kernel the three envs call came from the shipped cache
    assert got["again"] == 0  # filed once: a second seed finds them there
    # The same steps on the NumPy twin (dispatch told no model runs compiled): the same numbers,
    # to rounding.
    monkeypatch.setattr(dispatch, "use_compiled", lambda model, compiled=None: False)
    for env_id, obs in got["obs"].items():
        twin = gym.make(env_id)
        twin.reset(seed=0)
        for _ in range(20):
            o = twin.step(np.full(twin.action_space.shape, 0.1))[0]
        np.testing.assert_allclose(obs, o, rtol=SAME_FORMULA, atol=SAME_FORMULA, err_msg=env_id)


def test_shipped_kernels_from_another_numba_are_not_used(generic_cache, tmp_path):
    other = tmp_path / "other"
    shutil.copytree(generic_cache, other)
    manifest = json.loads((other / "manifest.json").read_text())
    manifest["numba"] = "0.0.1"
    (other / "manifest.json").write_text(json.dumps(manifest))
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "empty"))
    code = "import sys; from softrigid.envs import kernel_cache as k; print(k.seed(sys.argv[1]))"
    done = subprocess.run(
        [sys.executable, "-c", code, str(other)], capture_output=True, text=True, env=env
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["0"]
    assert not list((tmp_path / "empty").rglob("*.nbi"))  # nothing filed: numba compiles
