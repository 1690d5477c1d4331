"""Start project nodes as real processes (`ros2 run`) for tests over DDS."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
import os
from pathlib import Path
import signal
import subprocess
import time


@contextmanager
def ros2_run(package: str, exe: str, params: dict[str, object], log: Path,
             remaps: Sequence[str] = ()) -> Iterator[subprocess.Popen]:
    """`ros2 run package exe --ros-args -p k:=v ... -r r ...`, stopped with SIGINT on exit.

    remaps: `-r` arguments, e.g. `__ns:=/robot1`.
    """
    args = ['ros2', 'run', package, exe, '--ros-args']
    for k, v in params.items():
        args += ['-p', f'{k}:={v}']
    for r in remaps:
        args += ['-r', r]
    out = log.open('w')
    proc = subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT,
                            env=dict(os.environ, PYTHONUNBUFFERED='1'))
    try:
        yield proc
    finally:
        stop(proc)
        out.close()


def stop(proc: subprocess.Popen, grace: float = 5.0) -> int:
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        if proc.poll() is not None:
            break
        proc.send_signal(sig)
        end = time.monotonic() + grace
        while time.monotonic() < end and proc.poll() is None:
            time.sleep(0.05)
    return proc.wait()


def wait_log(log: Path, text: str, timeout: float) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if log.exists() and text in log.read_text(errors='replace'):
            return
        time.sleep(0.05)
    raise AssertionError(f'{text!r} not in {log} after {timeout} s:\n'
                         f'{log.read_text(errors="replace") if log.exists() else ""}')
