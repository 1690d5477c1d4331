"""Behaviour-cloning warm start for GaitNet (imitates the scripted crawl).

The code is gaitnet_training.pretrain_bc; `--help` lists the options."""

import sys

from gaitnet_training.pretrain_bc import main

if __name__ == '__main__':
    sys.exit(main())
