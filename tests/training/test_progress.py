"""training/progress.py: a bar only on a terminal and without --no-progress; log lines on
stdout either way."""

from __future__ import annotations

import io
import sys

from gaitnet_training import progress
import pytest


class Terminal(io.StringIO):
    """A stderr that says it is a terminal (what tqdm draws on)."""

    def isatty(self) -> bool:
        return True


def _run(no_progress: bool, stderr: io.StringIO, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, 'stderr', stderr)
    bar = progress.progress_bar(no_progress, total=3, unit='it', desc='job')
    for i in range(3):
        progress.say(bar, f'line {i}')
        bar.update()
    bar.close()


def test_bar_on_a_terminal(monkeypatch: pytest.MonkeyPatch,
                           capsys: pytest.CaptureFixture[str]) -> None:
    err = Terminal()
    _run(False, err, monkeypatch)
    assert 'job' in err.getvalue() and '3/3' in err.getvalue()
    assert capsys.readouterr().out.splitlines() == ['line 0', 'line 1', 'line 2']


@pytest.mark.parametrize('no_progress, stderr', [(True, Terminal()), (False, io.StringIO())],
                         ids=['no-progress', 'not-a-terminal'])
def test_no_bar(no_progress: bool, stderr: io.StringIO, monkeypatch: pytest.MonkeyPatch,
                capsys: pytest.CaptureFixture[str]) -> None:
    _run(no_progress, stderr, monkeypatch)
    assert stderr.getvalue() == ''
    assert capsys.readouterr().out.splitlines() == ['line 0', 'line 1', 'line 2']
