# Source this file (bash) to get the project's ROS 2 environment:
#   source scripts/env.sh
# It does not install anything; scripts/setup.sh does (and sources this file itself).
#
# - With a ROS 2 distro in /opt/ros/<distro> (NCTF_ROS_SETUP points at its setup.bash,
#   chosen by setup.sh), that distro is sourced; otherwise the ROS 2 Jazzy pip wheels in
#   the venv are made visible to CMake, colcon, ament and the dynamic loader.
# - Then the workspace overlay ros2_ws/install (or NCTF_WS_INSTALL) is sourced if built.
# - Defaults for the DDS layer: Fast DDS over UDP on 127.0.0.1 only (NCTF_DISCOVERY
#   below). Set ROS_DOMAIN_ID yourself to keep separate graphs apart.

_nctf_repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_nctf_venv="${NCTF_VENV:-$_nctf_repo/.venv}"

_nctf_prepend() {  # _nctf_prepend VAR DIR: put DIR first in the colon list VAR, once
  local var="$1" dir="$2" cur
  cur="${!var-}"
  case ":$cur:" in
    *":$dir:"*) ;;
    *) if [ -n "$cur" ]; then export "$var=$dir:$cur"; else export "$var=$dir"; fi ;;
  esac
}

if [ -z "${NCTF_ROS_SETUP-}" ] && [ -z "${NCTF_USE_WHEELS-}" ]; then
  for _d in /opt/ros/jazzy /opt/ros/kilted /opt/ros/rolling; do
    if [ -f "$_d/setup.bash" ]; then NCTF_ROS_SETUP="$_d/setup.bash"; break; fi
  done
  unset _d
fi

if [ -n "${NCTF_ROS_SETUP-}" ] && [ -z "${NCTF_USE_WHEELS-}" ]; then
  # A full ROS 2 install: its setup script sets every path. The ROS setup scripts read
  # unset variables, so relax nounset around them.
  case $- in *u*) _nctf_u=1; set +u ;; *) _nctf_u= ;; esac
  # shellcheck disable=SC1090
  source "$NCTF_ROS_SETUP"
  [ -n "$_nctf_u" ] && set -u
  unset _nctf_u
  export NCTF_ROS_SETUP
else
  # ROS 2 from pip wheels: they install into the venv prefix (share/, lib/, include/).
  _nctf_site="$_nctf_venv/lib/python3.11/site-packages"
  _nctf_prepend AMENT_PREFIX_PATH "$_nctf_venv"
  _nctf_prepend CMAKE_PREFIX_PATH "$_nctf_venv"
  for _l in "$_nctf_site"/ros_*.libs; do
    [ -d "$_l" ] && _nctf_prepend LD_LIBRARY_PATH "$_l"
  done
  unset _l _nctf_site
  _nctf_prepend LD_LIBRARY_PATH "$_nctf_venv/lib"
  # The wheels' .pth bootstrapper re-executes Python to set LD_LIBRARY_PATH; it is set
  # here already, so tell it not to.
  export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
  export ROS_DISTRO="${ROS_DISTRO:-jazzy}"
  export ROS_VERSION=2
  export ROS_PYTHON_VERSION=3
fi

if [ -x "$_nctf_venv/bin/python" ]; then
  _nctf_prepend PATH "$_nctf_venv/bin"
  export VIRTUAL_ENV="$_nctf_venv"
fi

export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# Discovery scope (docs/security.md), NCTF_DISCOVERY:
#   loopback (default)  UDP on 127.0.0.1 only, no shared memory: Fast DDS with the profile
#                       below; rmw_fastrtps reads a profile only with the SUBNET range
#   localhost           rmw's ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: peers on this host
#                       only, over shared memory and UDP sockets bound to every interface
#   subnet              the network: read docs/security.md first
_nctf_profile="$_nctf_repo/ros2_ws/src/nctf_bringup/config/fastdds_loopback_udp.xml"
if [ "${FASTRTPS_DEFAULT_PROFILES_FILE-}" = "$_nctf_profile" ]; then
  unset FASTRTPS_DEFAULT_PROFILES_FILE  # ours, from an earlier sourcing: decided again below
fi
export NCTF_DISCOVERY="${NCTF_DISCOVERY:-loopback}"
if [ "$NCTF_DISCOVERY" = loopback ] && [ "$RMW_IMPLEMENTATION" != rmw_fastrtps_cpp ]; then
  echo "env.sh: NCTF_DISCOVERY=loopback is a Fast DDS profile; with $RMW_IMPLEMENTATION" \
       "discovery is NCTF_DISCOVERY=localhost instead" >&2
  NCTF_DISCOVERY=localhost
elif [ "$NCTF_DISCOVERY" = loopback ] && [ ! -r "$_nctf_profile" ]; then
  # without its profile the SUBNET range would reach the network
  echo "env.sh: $_nctf_profile is missing; discovery is NCTF_DISCOVERY=localhost" >&2
  NCTF_DISCOVERY=localhost
fi
unset ROS_LOCALHOST_ONLY
case "$NCTF_DISCOVERY" in
  loopback)
    export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET  # the profile keeps it to 127.0.0.1
    export FASTRTPS_DEFAULT_PROFILES_FILE="$_nctf_profile" ;;
  localhost)
    export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
    case "${ROS_DISTRO-}" in humble|iron) export ROS_LOCALHOST_ONLY=1 ;; esac ;;
  subnet)
    export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET ;;
  *)
    echo "env.sh: NCTF_DISCOVERY must be loopback, localhost or subnet, not '$NCTF_DISCOVERY'" >&2
    unset _nctf_profile
    return 1 ;;
esac
unset _nctf_profile

_nctf_ws="${NCTF_WS_INSTALL:-$_nctf_repo/ros2_ws/install}"
if [ -f "$_nctf_ws/local_setup.bash" ]; then
  case $- in *u*) _nctf_u=1; set +u ;; *) _nctf_u= ;; esac
  # colcon's script uses the Python colcon ran with (COLCON_PYTHON_EXECUTABLE if set).
  # shellcheck disable=SC1091
  COLCON_CURRENT_PREFIX="$_nctf_ws" source "$_nctf_ws/local_setup.bash"
  [ -n "$_nctf_u" ] && set -u
  unset _nctf_u
fi

export NCTF_REPO="$_nctf_repo"
unset _nctf_repo _nctf_venv _nctf_ws
unset -f _nctf_prepend
