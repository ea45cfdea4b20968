"""``python -m softrigid.experiments.sweep``: the command on its own."""

import sys

from . import main

if __name__ == "__main__":
    sys.exit(main())
