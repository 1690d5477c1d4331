"""Command tracking of a policy: survival and measured / commanded velocity per axis.

The code is gaitnet_training.command_tracking; `--help` lists the options."""

import sys

from gaitnet_training.command_tracking import main

if __name__ == '__main__':
    sys.exit(main())
