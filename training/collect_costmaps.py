"""Collect footstep cost-map training data on flat ground (thesis 3.3.2).

The code is gaitnet_training.collect_costmaps; `--help` lists the options."""

import sys

from gaitnet_training.collect_costmaps import main

if __name__ == '__main__':
    sys.exit(main())
