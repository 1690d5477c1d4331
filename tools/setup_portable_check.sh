#!/usr/bin/env bash
# Portable set-up check: build a venv the way `make setup` does (tools/install_lock.sh) in a
# temporary folder, with every local wheel source switched off, and import torch, mujoco and
# rclpy from it. It downloads everything from PyPI (several GB with PyPI's CUDA torch).
#
# Local wheel sources switched off: pip's config files (PIP_CONFIG_FILE=/dev/null skips
# /etc/pip.conf, /etc/xdg/pip/pip.conf and ~/.config/pip/pip.conf with their find-links,
# extra-index-url and constraint), PIP_FIND_LINKS / PIP_EXTRA_INDEX_URL / PIP_INDEX_URL /
# PIP_NO_INDEX / PIP_CONSTRAINT from the environment, and pip's cache (--no-cache-dir). A
# wheel installed from a local path fails the check.
# Usage: tools/setup_portable_check.sh [WORKDIR]   (default: a new folder under /tmp, removed
#   at the end unless KEEP=1). PYTHON: the interpreter (default Debian's /usr/bin/python3.11).
#   TORCH_INDEX_URL: as in tools/install_lock.sh (e.g. https://download.pytorch.org/whl/cpu).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
work="${1:-$(mktemp -d /tmp/gaitnet-portable.XXXXXX)}"
mkdir -p "$work"
py="${PYTHON:-/usr/bin/python3.11}"
[ -x "$py" ] || py=python3.11
unset PIP_FIND_LINKS PIP_EXTRA_INDEX_URL PIP_INDEX_URL PIP_NO_INDEX PIP_CONSTRAINT \
  PIP_REQUIRE_VIRTUALENV PIP_USER
export PIP_CONFIG_FILE=/dev/null PIP_FIND_LINKS='' PIP_NO_CACHE_DIR=1
export INSTALL_LOCK_QUIET=0  # pip's full output, checked below
venv="$work/venv"
log="$work/pip.log"
t0=$(date +%s)
echo "portable: $("$py" --version) at $py; venv $venv; pip log $log"
"$py" -m venv "$venv"
"$venv/bin/python" -m pip config debug > "$work/pip-config.txt" 2>&1 || true
if grep -qE 'find-links|extra-index-url|constraint|/opt/' "$work/pip-config.txt"; then
  echo "portable: FAILED: pip still sees a local source:" >&2
  cat "$work/pip-config.txt" >&2
  exit 1
fi
if ! bash "$root/tools/install_lock.sh" "$venv" > "$log" 2>&1; then
  tail -30 "$log" >&2
  echo "portable: FAILED: tools/install_lock.sh (log: $log)" >&2
  exit 1
fi
t_install=$(( $(date +%s) - t0 ))
if grep -E '^(Processing|Looking in links:) /' "$log"; then
  echo "portable: FAILED: a wheel came from a local path (above)" >&2
  exit 1
fi
# pip's "Downloading NAME (SIZE)" lines: how many wheels and how much came over the network
downloaded=$(awk '/^ *Downloading /{n++; v=$3; u=$4; sub(/[(]/, "", v); sub(/[)]/, "", u);
  s += (u == "GB" ? v * 1024 : u == "MB" ? v : u == "kB" ? v / 1024 : 0)}
  END {printf "%d wheels, %.0f MB", n, s}' "$log")
"$venv/bin/python" "$root/tools/fixup_ros_wheels.py" "$venv"
"$venv/bin/python" - <<'PY'
import mujoco
import rclpy
import torch

rclpy.init()
node = rclpy.create_node('portable_check')
node.destroy_node()
rclpy.shutdown()
m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><body><freejoint/><geom size=".1"/>'
                                   '</body></worldbody></mujoco>')
d = mujoco.MjData(m)
mujoco.mj_step(m, d)
x = torch.ones(3, 3) @ torch.ones(3)
assert float(x.sum()) == 9.0
print(f'portable: imports ok: torch {torch.__version__} (CUDA build: {torch.version.cuda}), '
      f'mujoco {mujoco.__version__}, rclpy from {rclpy.__file__.rsplit("/", 2)[0]}')
PY
venv_size=$(du -sh "$venv" | cut -f1)
echo "portable: OK in $(( $(date +%s) - t0 )) s (install $t_install s; downloaded from PyPI:" \
  "$downloaded); venv $venv_size"
if [ "${KEEP:-0}" != 1 ] && [ -z "${1:-}" ]; then
  rm -rf "$work"
fi
