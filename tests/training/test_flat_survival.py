"""flat_survival.py: one short episode per seed, JSON output, bad policy -> exit 2."""

from __future__ import annotations

import json
from pathlib import Path

from gaitnet_training import flat_survival


def test_short_run_writes_json(tmp_path: Path) -> None:
    out = tmp_path / 'flat.json'
    assert flat_survival.main(['--policy', 'scripted', '--seeds', '2', '--duration', '2',
                               '--speed', '0.1', '--json', str(out)]) == 0
    d = json.loads(out.read_text())
    assert d['episodes'] == 2 and d['survival'] == 1.0
    assert all(e['steps'] > 0 for e in d['episodes_detail'])


def test_bad_policy_exits_2(capsys) -> None:
    assert flat_survival.main(['--policy', 'nope', '--seeds', '1']) == 2
    assert 'nope' in capsys.readouterr().err
