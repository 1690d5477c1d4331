"""The prose template of docs/RESULTS.md (gaitnet_training/templates/results.md): its
sections are the ones make_results fills, and a section fills in its values."""

from __future__ import annotations

from pathlib import Path
import re

from gaitnet_training import make_results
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
