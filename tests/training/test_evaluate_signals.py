"""A running evaluation stops cleanly on Ctrl-C and on `kill`, keeping its finished episodes,
also when started as a shell background job (SIGINT ignored)."""

from __future__ import annotations

import csv
import json
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

ROOT = Path(__file__).resolve().parents[2]


def ignore_sigint() -> None:  # what `cmd &` in a non-interactive shell does
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def data_rows(path: Path) -> int:
    if not path.is_file():
        return 0
    with path.open(newline='') as f:
        return len(list(csv.DictReader(f)))


@pytest.mark.parametrize(('sig', 'workers', 'backend'), [
    (signal.SIGINT, 1, 'mp'), (signal.SIGTERM, 2, 'mp'),
    # Ray installs a SIGTERM handler of its own, and a handler raising inside its waits
    # would surface as a SystemError: the run must stop the same way.
    (signal.SIGTERM, 2, 'ray')])
def test_signal_stops_the_run_and_keeps_episodes(tmp_path: Path, sig: signal.Signals,
                                                  workers: int, backend: str) -> None:
    out = tmp_path / 'run'
    cmd = [sys.executable, str(ROOT / 'training' / 'evaluate.py'), '--policy', 'scripted',
           '--void-densities', '0', '--velocities', '0.1', '--trials', '40', '--duration', '1',
           '--workers', str(workers), '--backend', backend, '--batch', '1', '--out', str(out),
           '--no-progress']
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=ignore_sigint)
    try:
        deadline = time.monotonic() + 240
        while data_rows(out / 'results.csv') < 1:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, 'no episode finished in 240 s'
            time.sleep(0.2)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 128 + sig, err
    assert 'stopped early' in err and 'rerun the same command' in err
    summary = json.loads((out / 'summary.json').read_text())
    run = summary['runs'][-1]
    assert run['stopped'].endswith(f'({sig.name})')
    n = data_rows(out / 'results.csv')
    assert 1 <= n < 40 and run['episodes_run'] == n == summary['episodes']
