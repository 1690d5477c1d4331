"""The results.csv format of training/evaluate.py, for every script that reads it.

One row per episode; `cell` names a grid cell (cell_name), `swings` holds the finished
swings as leg:lift-off:duration (parse_swings). complete_rows() is the one rule for which
rows count: evaluate.py rewrites its file with them before resuming, the report scripts
read them without touching a file that a running evaluation may be appending to.

Provenance: every row carries `provenance`, COMMIT/CONFIG (provenance_tag): the commit that
ran it and a digest of its folder's config.json. A folder is one command at one commit:
evaluate.py resumes only with the same tag, and provenance_problem() names any row that
does not match its folder (copied from another folder, or run by another commit). Folders
from before the column are legacy: their rows cannot be checked. A folder with a
SUPERSEDED file is left out of the reports; the file says why.

Paired comparisons: paired_rows() matches two folders' episodes (same cell and trial, or
cell and seed), discordant() counts the episodes only one survived, mcnemar_p() is the
exact test on them.
"""

from __future__ import annotations

from collections.abc import Iterable
import csv
import hashlib
import json
import math
from pathlib import Path
from typing import Any

PROVENANCE = 'provenance'  # the results.csv column
SUPERSEDED = 'SUPERSEDED'  # a folder's file: left out of the reports, the text says why


def cell_name(void_density: float, velocity: float) -> str:
    return f'd{void_density:.2f}_v{velocity:.2f}'


def parse_swings(text: str) -> list[tuple[int, float, float]]:
    """'leg:start:duration ...' -> [(leg, start s, duration s), ...] sorted by start."""
    out = []
    for item in text.split():
        parts = item.split(':')
        if len(parts) != 3:
            raise ValueError(f'bad swing record {item!r}: want leg:start:duration')
        try:
            leg, start, dur = int(parts[0]), float(parts[1]), float(parts[2])
        except ValueError:
            raise ValueError(f'bad swing record {item!r}: not numbers') from None
        if not (math.isfinite(start) and math.isfinite(dur)) or dur < 0.0:
            raise ValueError(f'bad swing record {item!r}: non-finite or negative time')
        out.append((leg, start, dur))
    return sorted(out, key=lambda s: (s[1], s[0]))


def complete_rows(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    """The complete rows, each episode (cell, trial) once (the first: episodes are
    deterministic). A run killed while writing leaves a partial last line."""
    good, seen = [], set()
    for r in rows:
        if not (r.get('cell') and None not in r.values()
                and all(r.get(k) not in (None, '') for k in ('ticks', 'survived', 'trial'))):
            continue
        if (r['cell'], r['trial']) not in seen:
            seen.add((r['cell'], r['trial']))
            good.append(r)
    return good


def read_complete_rows(path: Path) -> list[dict[str, str]]:
    """complete_rows() of a results.csv, read-only."""
    with Path(path).open(newline='') as f:
        return complete_rows(list(csv.DictReader(f)))


def config_digest(config: Any) -> str:
    """sha256 (12 hex digits) of a run config as JSON with sorted keys."""
    text = json.dumps(config, sort_keys=True, separators=(',', ':'))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def provenance_tag(commit: str, config: Any) -> str:
    return f'{commit}/{config_digest(config)}'


def is_legacy(path: Path) -> bool:
    """A results.csv written before rows carried their provenance."""
    with Path(path).open(newline='') as f:
        header = next(csv.reader(f), [])
    return bool(header) and PROVENANCE not in header


def superseded(folder: Path) -> str:
    """Why a results folder is superseded ('' when it is not)."""
    path = Path(folder) / SUPERSEDED
    return (path.read_text().strip() or 'superseded') if path.is_file() else ''


def provenance_problem(folder: Path) -> str:
    """'' when every row of the folder's results.csv was run by the one command its
    summary.json and config.json record; else what is wrong. Legacy folders are not checked
    (is_legacy)."""
    folder = Path(folder)
    csv_path, config_path = folder / 'results.csv', folder / 'config.json'
    if not csv_path.is_file() or is_legacy(csv_path):
        return ''
    if not config_path.is_file():
        return f'{folder.name}/: results.csv without config.json'
    digest = config_digest(json.loads(config_path.read_text()))
    commits: set[str] = set()
    if (folder / 'summary.json').is_file():
        runs = json.loads((folder / 'summary.json').read_text()).get('runs', [])
        commits = {r['commit'] for r in runs if r.get('episodes_run', 0) > 0}
    tags = {}
    for r in read_complete_rows(csv_path):
        tags.setdefault(r.get(PROVENANCE, ''), f'{r["cell"]} trial {r["trial"]}')
    for tag, first in tags.items():
        commit, _, row_digest = tag.rpartition('/')
        if row_digest != digest:
            return (f'{folder.name}/: row {first} has config {row_digest or "(none)"}, '
                    f'config.json is {digest}: rows from another run')
        if commits and commit not in commits:
            return (f'{folder.name}/: row {first} was run by commit {commit}, which no run '
                    f'in summary.json records ({", ".join(sorted(commits))})')
    if len(tags) > 1:
        return (f'{folder.name}/: rows of {len(tags)} commits '
                f'({", ".join(sorted(t.rpartition("/")[0] for t in tags))}): one folder is '
                'one command at one commit')
    return ''


def mcnemar_p(b: int, c: int) -> float:
    """Exact two-sided McNemar p-value of b vs c discordant pairs (binomial, p = 1/2)."""
    n = b + c
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(b, c) + 1))
    return min(1.0, 2.0 * tail / 2.0 ** n)


def paired_rows(a: list[dict[str, str]], b: list[dict[str, str]],
                key: tuple[str, ...] = ('cell', 'trial')
                ) -> list[tuple[dict[str, str], bool, bool]]:
    """The episodes of `a` that `b` also ran (the same `key` columns: cell and trial, so the
    same seed within one seed set; ('cell', 'seed') across folders of any seed set): each
    row of `a` with whether `a` and `b` survived it."""
    base = {tuple(r[k] for k in key): r['survived'] == '1' for r in b}
    return [(r, r['survived'] == '1', base[tuple(r[k] for k in key)]) for r in a
            if tuple(r[k] for k in key) in base]


def discordant(pairs: Iterable[tuple[dict[str, str], bool, bool]]) -> tuple[int, int, int]:
    """(pairs, only `a` survived, only `b` survived) of paired_rows' triples."""
    n = only_a = only_b = 0
    for _, x, y in pairs:
        n, only_a, only_b = n + 1, only_a + (x and not y), only_b + (y and not x)
    return n, only_a, only_b


__all__ = ['PROVENANCE', 'SUPERSEDED', 'cell_name', 'complete_rows', 'config_digest',
           'discordant', 'is_legacy', 'mcnemar_p', 'paired_rows', 'parse_swings',
           'provenance_problem', 'provenance_tag', 'read_complete_rows', 'superseded']
