# Source me: `source env.sh` (bash). Activates the project venv and the colcon overlay,
# and sets safe ROS 2 defaults. Run `make setup` first (make demo / make test do it).
_gaitnet_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"
if [ ! -f "$_gaitnet_root/.venv/bin/activate" ]; then
  echo "env.sh: no virtual environment at $_gaitnet_root/.venv: run 'make setup' first" >&2
  return 1 2>/dev/null || exit 1
fi
if [ ! -f "$_gaitnet_root/ros2_ws/install/setup.bash" ]; then
  echo "env.sh: the workspace is not built ($_gaitnet_root/ros2_ws/install/setup.bash missing): run 'make setup' first" >&2
  return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
. "$_gaitnet_root/.venv/bin/activate"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
# colcon's setup.bash wants these unset-safe
# shellcheck disable=SC1091
. "$_gaitnet_root/ros2_ws/install/setup.bash"
# Discovery stays on this host; a project domain id unless the user chose one.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# One BLAS/OpenMP thread: the hot loops are small matrices (see bench/).
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}" OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}" MKL_NUM_THREADS="${MKL_NUM_THREADS:-1}"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
export GAITNET_ROOT="$_gaitnet_root"
unset _gaitnet_root
