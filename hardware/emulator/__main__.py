"""``python -m softrigid.hardware.emulator``: ``softrigid emulate``, with the same options and exit statuses."""

from softrigid.experiments.cli import run_module

if __name__ == "__main__":
    run_module("emulate")
