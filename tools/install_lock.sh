#!/usr/bin/env bash
# Install requirements.lock into a venv: every pin with --no-deps (the lock is complete) except
# torch, which is installed with its dependencies. Where a CPU build of the pinned torch is
# offered (a local wheel folder, or TORCH_INDEX_URL) pip picks it and the dependencies are the
# lock's; from PyPI's default index torch is the CUDA build, and pip adds the nvidia-* and triton
# wheels it pins (several GB, see the README's set-up section).
# Usage: tools/install_lock.sh VENV   (make setup and tools/setup_portable_check.sh run it)
#   TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu: take torch from that index (CPU
#   wheels, no CUDA libraries); PyPI stays the index of everything else.
#   INSTALL_LOCK_QUIET=0: pip's full output (which file came from where).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
venv="${1:?usage: tools/install_lock.sh VENV}"
pip=("$venv/bin/python" -m pip install --disable-pip-version-check)
[ "${INSTALL_LOCK_QUIET:-1}" = 0 ] || pip+=(-q)
torch_pin=$(grep -E '^torch==' "$root/requirements.lock") || {
  echo "install_lock: no torch== pin in requirements.lock" >&2; exit 2; }
"${pip[@]}" --no-deps -r <(grep -vE '^torch==' "$root/requirements.lock")
if [ -n "${TORCH_INDEX_URL:-}" ]; then
  "${pip[@]}" --index-url "$TORCH_INDEX_URL" --extra-index-url https://pypi.org/simple \
    "$torch_pin"
else
  "${pip[@]}" "$torch_pin"
fi
