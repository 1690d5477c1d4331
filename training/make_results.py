"""Regenerate docs/RESULTS.md from the result folders results/*/.

The code is gaitnet_training.make_results; `--help` lists the options."""

import sys

from gaitnet_training.make_results import main

if __name__ == '__main__':
    sys.exit(main())
