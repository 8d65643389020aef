# Source me (bash): makes this shell, and processes it starts, ready to import rclpy and
# the workspace's packages without the ROS wheels' re-exec of the interpreter, with the
# commands (mlmpc-campaign, ...: src/mlmpc_cli) on PATH.
#   source scripts/env.sh
# MLMPC_ENV_NO_WORKSPACE=1 skips the colcon workspace (used by setup.sh before building).

_mlmpc_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
_mlmpc_venv="$_mlmpc_root/.venv"
_mlmpc_site="$_mlmpc_venv/lib/python3.11/site-packages"

# Prepend a directory to a colon list once, so sourcing twice changes nothing.
_mlmpc_prepend() {
  case ":${!1:-}:" in
    *":$2:"*) ;;
    *) export "$1=$2${!1:+:${!1}}" ;;
  esac
}

export MLMPC_ROOT="$_mlmpc_root"
export VIRTUAL_ENV="$_mlmpc_venv"
_mlmpc_prepend PATH "$_mlmpc_venv/bin"

# What ros_wheels_bootstrapper would compute before re-executing: the venv's lib/ and
# every site-packages/ros_*.libs. Setting it, with the guard, before Python starts
# means no os.execve (which would restart pytest and lose its state).
for _d in "$_mlmpc_venv/lib" "$_mlmpc_site"/ros_*.libs; do
  [ -d "$_d" ] && _mlmpc_prepend LD_LIBRARY_PATH "$_d"
done
export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1

# The venv is the underlay prefix (ament index, CMake configs of the wheels).
_mlmpc_prepend AMENT_PREFIX_PATH "$_mlmpc_venv"
_mlmpc_prepend CMAKE_PREFIX_PATH "$_mlmpc_venv"
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
# Discovery stays on this host unless the caller widened it.
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
export PYTHONUNBUFFERED=1

if [ -z "${MLMPC_ENV_NO_WORKSPACE:-}" ] && [ -f "$_mlmpc_root/ros2_ws/install/setup.bash" ]; then
  # setup.bash reads unset variables; relax nounset around it.
  _mlmpc_u=$(set +o | grep nounset)
  set +u
  # shellcheck disable=SC1091
  source "$_mlmpc_root/ros2_ws/install/setup.bash"
  eval "$_mlmpc_u"
fi
unset _mlmpc_root _mlmpc_venv _mlmpc_site _d _mlmpc_u
unset -f _mlmpc_prepend
