"""softrigid.hardware: the real testbed over dynamixel-sdk and its device emulator (see the issues)."""
