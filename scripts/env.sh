# Source me: puts this shell in rhex_flip's built environment
# (the project venv, ROS 2 Jazzy, and install/setup.bash).
_rhex_root=$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)
if [ ! -f "$_rhex_root/install/setup.bash" ]; then
  echo "rhex_flip is not built yet: run 'make setup' in $_rhex_root" >&2
  return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
source "$_rhex_root/.venv/bin/activate"
case ":${AMENT_PREFIX_PATH:-}:" in
  *":$VIRTUAL_ENV:"*) ;;
  *) [ -d "$VIRTUAL_ENV/share/ament_index" ] && export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
esac
# install/setup.bash reads unset variables: relax nounset while sourcing it.
_rhex_u=$(set -o | awk '$1=="nounset"{print $2}')
set +u
# shellcheck disable=SC1091
source "$_rhex_root/install/setup.bash"
[ "$_rhex_u" = on ] && set -u
export RHEX_FLIP_ROOT="$_rhex_root"
unset _rhex_root _rhex_u
