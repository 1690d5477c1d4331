"""Safe output writing for the training scripts: refuse to overwrite, write by rename,
append whole lines, repair a truncated last line.

Every entry point that writes a model, a run folder or results uses these, so that no
command overwrites a shipped model or an existing output without an explicit flag, a
killed run leaves either the old or the new file (never half of one), and a resumed run
reads only complete CSV rows.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
import csv
import io
import os
from pathlib import Path
import sys
import tempfile
from typing import Any


def refuse_existing(paths: Iterable[Path | str], flag: str = '--force',
                    what: str = 'output') -> None:
    """SystemExit (code 2, the message names the files) when any of `paths` exists."""
    existing = [str(p) for p in paths if Path(p).exists()]
    if existing:
        print(f'error: {what} exists: {", ".join(existing)}; pass {flag} to overwrite it, '
              'or choose another path', file=sys.stderr)
        raise SystemExit(2)


def smoke_folder(prefix: str) -> Path:
    """A fresh temporary folder for a --smoke run given no explicit output path."""
    path = Path(tempfile.mkdtemp(prefix=prefix))
    print(f'smoke run: writing into {path}', flush=True)
    return path


def atomic_write_text(path: Path | str, text: str) -> Path:
    """Write `text` to a temporary file beside `path`, fsync, then rename it over `path`."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=path.parent)
    try:
        with os.fdopen(fd, 'w') as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def csv_line(row: dict[str, Any], fieldnames: Sequence[str]) -> str:
    """One CSV row as a complete line (quoted as csv.DictWriter does)."""
    buf = io.StringIO()
    csv.DictWriter(buf, fieldnames=list(fieldnames), lineterminator='\n').writerow(row)
    return buf.getvalue()


def append_line(f: Any, line: str) -> None:
    """Append one complete line with a single write, flushed and synced to disk."""
    f.write(line)
    f.flush()
    os.fsync(f.fileno())


def drop_partial_line(path: Path | str, what: str = '') -> int:
    """Remove an unterminated last line (a run killed while writing it) from a text file.

    The complete lines are written to a temporary file that replaces `path` (never edited
    in place). Returns the number of characters dropped; warns on stderr when any.
    """
    path = Path(path)
    if not path.is_file():
        return 0
    text = path.read_text()
    if not text or text.endswith('\n'):
        return 0
    keep = text[:text.rfind('\n') + 1]
    dropped = len(text) - len(keep)
    print(f'warning: {what or path}: dropped a truncated last line ({dropped} characters: '
          f'{text[len(keep):][:60]!r}...)', file=sys.stderr)
    atomic_write_text(path, keep)
    return dropped
