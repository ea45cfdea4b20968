"""``python -m softrigid.hardware.emulator``: the command on its own."""

import sys

from . import main

if __name__ == "__main__":
    sys.exit(main())
