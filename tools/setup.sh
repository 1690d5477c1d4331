#!/usr/bin/env bash
# Idempotent project set-up: .venv from requirements.lock, ROS wheel fix-ups, the `ros2`
# subset command, Debian runtime libraries for headless rendering, and `colcon build`.
# A second run with nothing changed only checks stamps and returns in seconds.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
venv="$root/.venv"
t0=$(date +%s)

# 1. Debian packages, installed only when missing (needs root, as on these machines): Python
#    3.11 with venv/ensurepip (Debian's python3.11-venv), headless OpenGL for MuJoCo's
#    offscreen renderer, cmake/g++ for the message packages.
is_py311() { "$1" -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 11) else 1)' >/dev/null 2>&1; }
py="${PYTHON:-python3.11}"
command -v "$py" >/dev/null 2>&1 || py=python3
need_apt=()
is_py311 "$py" || need_apt+=(python3.11)
if [ -x "$venv/bin/python" ] && ! "$venv/bin/python" -m pip --version >/dev/null 2>&1; then
  echo "setup: $venv has no pip (made without python3.11-venv?): making it again" >&2
  rm -rf "$venv"
fi
if [ ! -x "$venv/bin/python" ]; then  # can this Python make a venv with pip?
  probe=$(mktemp -d)
  "$py" -m venv "$probe/venv" >/dev/null 2>&1 || need_apt+=(python3.11-venv)
  rm -rf "$probe"
fi
for lib in libEGL.so.1 libOSMesa.so.8 libGL.so.1; do
  ldconfig -p | grep -q "$lib" || need_apt+=("$lib")
done
command -v cmake >/dev/null || need_apt+=(cmake)
command -v g++ >/dev/null || need_apt+=(g++)
if [ ${#need_apt[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "setup: installing Debian packages for: ${need_apt[*]}"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
      python3.11 python3.11-venv libegl1 libegl-mesa0 libosmesa6 libgl1 cmake g++ >/dev/null
    is_py311 "$py" || py=python3.11
  else
    echo "setup: warning: missing ${need_apt[*]}; install python3.11 python3.11-venv libegl1 libegl-mesa0 libosmesa6 libgl1 cmake g++ (the venv, rendering and the msg build need them)" >&2
  fi
fi
"$py" -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 11) else 1)' || {
  echo "setup: Python 3.11 is required (the ROS 2 Jazzy wheels are cp311); found $("$py" --version)" >&2
  exit 2
}

# 2. The venv, from the lock (tools/install_lock.sh: the pins with --no-deps, torch with its
#    dependencies).
[ -x "$venv/bin/python" ] || "$py" -m venv "$venv"
lock_sha=$(cat requirements.lock tools/install_lock.sh | sha256sum | cut -d' ' -f1)
if [ "$(cat "$venv/.lock-sha" 2>/dev/null)" != "$lock_sha" ]; then
  echo "setup: installing requirements.lock into .venv (first run: a minute with a CPU torch wheel, several with PyPI's CUDA torch)"
  bash tools/install_lock.sh "$venv"
  "$venv/bin/python" tools/fixup_ros_wheels.py "$venv"
  echo "$lock_sha" > "$venv/.lock-sha"
fi

# 3. `ros2`: the project's subset, which hands over to a real ros2cli when one is on PATH.
cat > "$venv/bin/ros2" <<'SH'
#!/bin/sh
# ros2 subset from gaitnet_tools (hands over to a real ros2cli later on PATH, if any)
exec python -m gaitnet_tools.ros2cli "$@"
SH
chmod +x "$venv/bin/ros2"

# 4. colcon build (symlink install: Python edits need no rebuild), skipped when nothing changed.
src_sha=$(cd ros2_ws/src && find . -type f \( -name '*.msg' -o -name '*.srv' -o -name 'CMakeLists.txt' \
  -o -name 'package.xml' -o -name 'setup.py' -o -name 'setup.cfg' -o -path '*/config/*' \
  -o -path '*/launch/*' -o -path '*/layouts/*' -o -path '*/resource/*' -o -path '*/models/*' \) -print0 | sort -z \
  | xargs -0 sha256sum | sha256sum | cut -d' ' -f1)
if [ "$(cat ros2_ws/.build-sha 2>/dev/null)" != "$src_sha" ] || [ ! -f ros2_ws/install/setup.bash ]; then
  echo "setup: colcon build"
  (
    # shellcheck disable=SC1091
    . "$venv/bin/activate"
    export AMENT_PREFIX_PATH="$venv" CMAKE_PREFIX_PATH="$venv"
    cd ros2_ws
    build() {
      colcon build --symlink-install --event-handlers console_cohesion- summary+ 2>&1 \
        | grep -v "doesn't contain any 'local_setup"
      return "${PIPESTATUS[0]}"
    }
    if ! build; then
      # An incremental symlink build trips over files removed from the sources (stale
      # links in build/): build once more from scratch before giving up.
      echo "setup: colcon build failed; retrying from a clean build/ and install/" >&2
      rm -rf build install
      build || { echo "setup: colcon build failed" >&2; exit 1; }
    fi
    test -f install/setup.bash
  )
  echo "$src_sha" > ros2_ws/.build-sha
fi
echo "setup: ready in $(( $(date +%s) - t0 )) s  (next: source env.sh)"
