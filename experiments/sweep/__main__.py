"""``python -m softrigid.experiments.sweep``: ``softrigid sweep``, with the same options and exit statuses."""

from softrigid.experiments.cli import run_module

if __name__ == "__main__":
    run_module("sweep")
