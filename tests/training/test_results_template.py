"""The prose template of docs/RESULTS.md (gaitnet_training/templates/results.md): its
sections are the ones make_results fills, and a section fills in its values; the held-out
thesis-protocol section and the extended block's."""

from __future__ import annotations

import csv
import json
from pathlib import Path
import re

from gaitnet_training import make_results
from gaitnet_training.evaluation.spec import CSV_FIELDS, SEED_SETS
import pytest


def test_every_section_is_filled_and_every_fill_has_a_section() -> None:
    used = set(re.findall(r"prose\('(\w+)'", Path(make_results.__file__).read_text()))
    assert used == set(make_results.template_sections())


def test_a_section_fills_in_its_values() -> None:
    lines = make_results.prose('paired', name_a='A', name_b='B')
    assert lines[0].startswith('Paired by seed, A vs B (both ran the same terrains)')
    assert lines[-1] == ''
    with pytest.raises(KeyError):
        make_results.prose('paired', name_a='A')


def test_sections_run_to_the_next_marker(tmp_path: Path) -> None:
    f = tmp_path / 't.md'
    f.write_text('preamble\n<!-- section a -->\nx {v}\n\n<!-- section b -->\ny\n')
    assert make_results.template_sections(f) == {'a': 'x {v}\n', 'b': 'y'}


def fake_run(root: Path, name: str, protocol: str, seed: int, lost: set[tuple[str, int]],
             densities: tuple[float, ...] = (0.1, 0.3),
             velocities: tuple[float, ...] = (0.05, 0.2)) -> None:
    """A results folder of 2 trials per cell, every episode survived but those in `lost`."""
    folder = root / name
    folder.mkdir()
    (folder / 'config.json').write_text(json.dumps(
        {'policy': {'name': name}, 'protocol': {'name': protocol}, 'seed': seed}))
    (folder / 'summary.json').write_text(json.dumps(
        {'policy': name, 'densities': list(densities), 'velocities': list(velocities),
         'trials': 5}))
    with (folder / 'results.csv').open('w', newline='') as f:
        w = csv.DictWriter(f, CSV_FIELDS, restval='0')
        w.writeheader()
        for d in densities:
            for v in velocities:
                for t in range(2):
                    cell = f'd{d:.2f}_v{v:.2f}'
                    w.writerow({'cell': cell, 'void_density': f'{d:.2f}',
                                'velocity': f'{v:.2f}', 'trial': t,
                                'survived': int((cell, t) not in lost)})


def test_heldout_section_pairs_runs_and_reports_the_hard_block(tmp_path: Path) -> None:
    """Thesis-protocol runs on the held-out seeds get their own section: survival over all
    episodes run and over the hard block, and each pair by seed; other runs stay out."""

    def run(name: str, protocol: str, seed: int, lost: set[tuple[str, int]]) -> None:
        fake_run(tmp_path, name, protocol, seed, lost)

    heldout = SEED_SETS['heldout']
    run('a', 'thesis', heldout, {('d0.30_v0.20', 0), ('d0.30_v0.20', 1)})
    run('b', 'thesis', heldout, {('d0.10_v0.05', 0)})
    run('c_tuning', 'thesis', SEED_SETS['tuning'], set())
    run('d_project', 'project', heldout, set())
    text = '\n'.join(make_results.heldout_lines(tmp_path))
    assert '`a/`' in text and '`b/`' in text
    assert 'c_tuning' not in text and 'd_project' not in text
    assert '| `a/` | a | 8 of 20 | 6/8 (75.0%' in text
    assert '| 0/2 (0.0%' in text  # a's hard block: the two 30 % x 0.2 m/s episodes
    # paired: a alone survived 1 (b lost d0.10_v0.05 trial 0), b alone 2 (a's hard block)
    assert '| `a` vs `b` | 8 | 1 | 2 | 1 | 2 | 0 | 2 | 0.5 |' in text
    assert make_results.heldout_lines(tmp_path / 'none') == []


def test_extended_runs_have_their_own_section_and_stay_out_of_the_thesis_tables(
        tmp_path: Path) -> None:
    from gaitnet_training.evaluation.spec import EXTENDED_DENSITIES, EXTENDED_VELOCITIES

    block = (EXTENDED_DENSITIES, EXTENDED_VELOCITIES)
    d, v = EXTENDED_DENSITIES[0], EXTENDED_VELOCITIES[0]
    lost = {(f'd{d:.2f}_v{v:.2f}', 0)}
    fake_run(tmp_path, 'ext_a', 'extended', SEED_SETS['heldout'], lost, *block)
    fake_run(tmp_path, 'ext_b', 'extended', SEED_SETS['heldout'], set(), *block)
    fake_run(tmp_path, 'ext_tune', 'extended', SEED_SETS['tuning'], set(), (0.4, 0.55),
             (0.2, 0.3))
    fake_run(tmp_path, 'thesis_a', 'thesis', SEED_SETS['heldout'], set())
    text = '\n'.join(make_results.extended_lines(tmp_path))
    assert 'thesis_a' not in text
    assert '`ext_tune/`' in text and '| 0.30 | 2/2 | 2/2 |' in text
    assert '| `ext_a/` | ext_a | 8 of 20 | 7/8 (87.5%, 53-98%) | 7/8 (87.5%, 53-98%) |' in text
    assert '| `ext_a` vs `ext_b` | 8 | 0 | 1 | 1 | 8 | 0 | 1 | 1 |' in text
    held = '\n'.join(make_results.heldout_lines(tmp_path))
    assert '`thesis_a/`' in held and 'ext_' not in held
    assert make_results.is_extended(tmp_path / 'ext_a')
    assert not make_results.is_extended(tmp_path / 'thesis_a')
    assert make_results.extended_lines(tmp_path / 'none') == []
