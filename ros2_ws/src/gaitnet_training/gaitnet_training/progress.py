"""tqdm progress bars for the long training jobs (train_ppo.py, pretrain_bc.py).

A bar draws on stderr, and only when stderr is a terminal and --no-progress is not given;
the scripts' log lines stay on stdout. `say` prints a log line above a drawn bar (and plainly
when there is none), so the bar does not tear the line apart.
"""

from __future__ import annotations

import sys
from typing import Any

from tqdm import tqdm


def progress_enabled(no_progress: bool) -> bool:
    """Draw a bar: not --no-progress, and stderr is a terminal (not a log file or a pipe)."""
    isatty = getattr(sys.stderr, 'isatty', None)
    return not no_progress and bool(isatty and isatty())


def progress_bar(no_progress: bool, **kwargs: Any) -> tqdm:
    """A tqdm bar on stderr, disabled (no output at all) unless progress_enabled."""
    return tqdm(file=sys.stderr, disable=not progress_enabled(no_progress),
                dynamic_ncols=True, **kwargs)


def say(bar: tqdm, text: str) -> None:
    """One log line on stdout, flushed, written above the bar while one is drawn."""
    if bar.disable:
        print(text, flush=True)
    else:
        bar.write(text, file=sys.stdout)
        sys.stdout.flush()
