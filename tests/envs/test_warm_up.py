"""envs/warm_up.py: after ``warm_up()`` no env of any id compiles on its first step (single, vector,
threaded, the testbed twin's effects), checked in a fresh process by counting numba's signatures."""

from __future__ import annotations

import json

from fresh_process import run_python

# In a fresh process (this one has compiled whatever earlier tests ran): every numba dispatcher of
# softrigid.envs, its compiled signatures counted after warm_up and again after each env stepped.
SCRIPT = """
import json, sys
import gymnasium as gym
import numba.core.registry as registry
import softrigid.envs as se
from softrigid.envs.vector_env import MIN_THREADED_BATCH
from softrigid.envs.warm_up import warm_up

def compiled():
    modules = [m for name, m in list(sys.modules.items()) if name.startswith("softrigid.envs")]
    return {
        f"{m.__name__}.{name}": len(d.signatures)
        for m in modules
        for name, d in vars(m).items()
        if isinstance(d, registry.CPUDispatcher)
    }

seconds = warm_up()
warm = compiled()
for env_id in se.ENV_IDS:
    if "Hardware" in env_id:
        continue
    for kwargs in [{}] + ([{"effects": "testbed"}] if "Testbed" in env_id else []):
        env = gym.make(env_id, **kwargs)
        env.reset(seed=0)
        env.step(env.action_space.sample())
        env.close()
        for num_envs in (2, MIN_THREADED_BATCH):
            venv = gym.make_vec(env_id, num_envs=num_envs, **kwargs)
            venv.reset(seed=0)
            venv.step(venv.action_space.sample())
            venv.close()
stepped = compiled()
print(json.dumps({
    "seconds": seconds,
    "warm": sorted(name for name, count in warm.items() if count),
    "new": {name: stepped[name] - warm.get(name, 0) for name in stepped if stepped[name] != warm.get(name, 0)},
}))
"""


def test_after_warm_up_no_env_compiles_on_its_first_step():
    result = json.loads(run_python(SCRIPT).splitlines()[-1])
    assert result["new"] == {}, "compiled on an env's first step, after warm_up"
    assert isinstance(result["seconds"], float) and result["seconds"] > 0
    kernels = "softrigid.envs._kernels."
    for name in ("env_step_serial", "env_step_parallel", "env_step_fx_serial", "equilibrium"):
        assert kernels + name in result["warm"]
