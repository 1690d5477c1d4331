"""Where the repository is: the package lives at ros2_ws/src/gaitnet_training/ and the
colcon build installs it as a symlink, so the resolved module path leads back to the tree."""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[4]
