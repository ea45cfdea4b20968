"""The ``softrigid`` command line: one subcommand per job (more arrive with the controllers,
identification and hardware work)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def _cmd_list(args: argparse.Namespace) -> int:
    import gymnasium as gym
    from softrigid.envs import ENV_IDS, coupling_names

    print(f"{'id':28s} {'obs':>5s} {'act':>5s}  max_episode_steps")
    for env_id in ENV_IDS:
        env = gym.make(env_id)
        print(
            f"{env_id:28s} {env.observation_space.shape[0]:5d} {env.action_space.shape[0]:5d}  "
            f"{env.spec.max_episode_steps}"
        )
        env.close()
    print("coupling models:", ", ".join(coupling_names()))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="softrigid",
        description="Soft-rigid robots with intrinsic elastic coupling (Patterson, Della Santina, "
        "Rus, ICRA 2024): simulation, control, identification and hardware.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    p = sub.add_parser("list", help="list the registered environments and coupling models")
    p.set_defaults(func=_cmd_list)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
