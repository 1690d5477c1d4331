"""The thesis' evaluation grid (section 4.3): survival over void density x velocity.

The code is gaitnet_training.evaluation.cli; `--help` lists the options."""

import sys

from gaitnet_training.evaluation.cli import main

if __name__ == '__main__':
    sys.exit(main())
