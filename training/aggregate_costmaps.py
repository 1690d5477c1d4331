"""Cost-map data from the states a policy visits (DAgger-style aggregation).

The code is gaitnet_training.aggregate_costmaps; `--help` lists the options."""

import sys

from gaitnet_training.aggregate_costmaps import main

if __name__ == '__main__':
    sys.exit(main())
