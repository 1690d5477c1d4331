"""Train GaitNet with PPO in the in-process vectorised environment.

The code is gaitnet_training.train_ppo; `--help` lists the options."""

import sys

from gaitnet_training.train_ppo import main

if __name__ == '__main__':
    sys.exit(main())
