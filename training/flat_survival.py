"""Survival of a policy walking on flat ground.

The code is gaitnet_training.flat_survival; `--help` lists the options."""

import sys

from gaitnet_training.flat_survival import main

if __name__ == '__main__':
    sys.exit(main())
