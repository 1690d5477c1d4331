"""Trace one evaluation episode decision by decision.

The code is gaitnet_training.trace_episode; `--help` lists the options."""

import sys

from gaitnet_training.trace_episode import main

if __name__ == '__main__':
    sys.exit(main())
