# Source this to get the project's environment: the venv first on PATH (not
# the pyenv python3), the catkin devel space, and ROS logs kept out of ~/.ros.
_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export PATH="$_root/.venv/bin:/usr/bin:$PATH"
_had_u=0; case $- in *u*) _had_u=1; set +u;; esac
# shellcheck disable=SC1091
. "$_root/catkin_ws/devel/setup.bash"
[ "$_had_u" = 1 ] && set -u
unset _root _had_u
