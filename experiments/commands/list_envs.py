"""``softrigid list``: the command's options and its run."""

from __future__ import annotations

import argparse

HELP = "list the registered environments and coupling models"
DESCRIPTION = None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``softrigid list``."""
    pass


def run(args: argparse.Namespace) -> int:
    import gymnasium as gym
    from softrigid.envs import ENV_IDS, HARDWARE_ENV_ID, coupling_names

    print(f"{'id':30s} {'obs':>5s} {'act':>5s}  max_episode_steps")
    for env_id in ENV_IDS:
        env = gym.make(env_id)
        print(
            f"{env_id:30s} {env.observation_space.shape[0]:5d} {env.action_space.shape[0]:5d}  "
            f"{env.spec.max_episode_steps}"
        )
        env.close()
    # the hardware env is not made (it opens its port): its spaces are Testbed-v0's
    testbed = gym.make("softrigid/Testbed-v0")
    print(
        f"{HARDWARE_ENV_ID:30s} {testbed.observation_space.shape[0]:5d} "
        f"{testbed.action_space.shape[0]:5d}  {gym.spec(HARDWARE_ENV_ID).max_episode_steps}"
        "  (the real testbed: --env-kwargs port=/dev/ttyUSB0; task=force for the force task)"
    )
    testbed.close()
    print("coupling models:", ", ".join(coupling_names()))
    return 0
