"""Write requirements.lock from the venv: every pip-installed distribution, pinned.

`pip freeze` also lists the egg-info metadata that some ROS wheels carry inside them
(e.g. ros-action-msgs ships action_msgs-2.0.3.egg-info); those are not installable on their
own, so only *.dist-info distributions are pinned. torch is pinned without its +cpu local
label, which is how `pip install torch==2.13.0` finds the CPU build on these machines.
Usage: .venv/bin/python tools/freeze_lock.py > requirements.lock
"""

from __future__ import annotations

from importlib import metadata


def main() -> None:
    pins = set()
    for dist in metadata.distributions():
        path = str(getattr(dist, '_path', ''))
        if not path.endswith('.dist-info'):
            continue
        name, version = dist.metadata['Name'], dist.version
        if name.lower().startswith('gaitnet'):
            continue
        if name.lower() == 'torch':
            version = version.split('+')[0]
        pins.add(f'{name}=={version}')
    print('\n'.join(sorted(pins, key=str.lower)))


if __name__ == '__main__':
    main()
