"""How acyclic a policy's stepping is, from an evaluation's swings.

The code is gaitnet_training.gait_pattern; `--help` lists the options."""

import sys

from gaitnet_training.gait_pattern import main

if __name__ == '__main__':
    sys.exit(main())
