"""Make the ROS 2 Jazzy PyPI wheels usable by colcon/CMake inside this venv.

The message wheels export CMake targets that point at the wheel build host's Python
(/opt/python/cp311-cp311/...). Rewrite those prefixes to this interpreter's include and
site-packages directories. Idempotent: files already fixed are left untouched.
Usage: python tools/fixup_ros_wheels.py [VENV]
"""

from __future__ import annotations

from pathlib import Path
import sys
import sysconfig

BUILD_HOST_INCLUDE = '/opt/python/cp311-cp311/include/python3.11'
BUILD_HOST_SITE = '/opt/python/cp311-cp311/lib/python3.11/site-packages'


def main(argv: list[str]) -> int:
    venv = Path(argv[1] if len(argv) > 1 else sys.prefix)
    share = venv / 'share'
    if not share.is_dir():
        print(f'fixup: {share} does not exist: is {venv} a venv with the ROS wheels?',
              file=sys.stderr)
        return 2
    include = sysconfig.get_paths()['include']
    site = sysconfig.get_paths()['purelib']
    fixed = 0
    for path in share.rglob('*'):
        if not path.is_file() or path.is_symlink():
            continue
        text = path.read_text(errors='surrogateescape')
        if BUILD_HOST_INCLUDE not in text and BUILD_HOST_SITE not in text:
            continue
        text = text.replace(BUILD_HOST_INCLUDE, include).replace(BUILD_HOST_SITE, site)
        path.write_text(text, errors='surrogateescape')
        fixed += 1
    print(f'fixup: rewrote build-host Python paths in {fixed} files under {share}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
