"""Train the footstep cost-map network on collect_costmaps.py bags.

The code is gaitnet_training.train_costmap; `--help` lists the options."""

import sys

from gaitnet_training.train_costmap import main

if __name__ == '__main__':
    sys.exit(main())
