"""Re-run the failed episodes of an evaluation traced and classify them.

The code is gaitnet_training.failure_census; `--help` lists the options."""

import sys

from gaitnet_training.failure_census import main

if __name__ == '__main__':
    sys.exit(main())
