"""Side-by-side comparison of evaluation result folders.

The code is gaitnet_training.compare; `--help` lists the options."""

import sys

from gaitnet_training.compare import main

if __name__ == '__main__':
    sys.exit(main())
