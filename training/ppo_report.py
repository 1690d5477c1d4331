"""A PPO run's training metrics in blocks of iterations (markdown).

The code is gaitnet_training.ppo_report; `--help` lists the options."""

import sys

from gaitnet_training.ppo_report import main

if __name__ == '__main__':
    sys.exit(main())
