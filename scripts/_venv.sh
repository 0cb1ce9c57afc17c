# Sourced by the scripts in this folder: make sure a virtual environment with
# the package, all its extras, the ROS 2 Jazzy wheels and the test tools
# exists, and export VENV.
#
# Locked (the default): .venv holds exactly the versions of
# requirements/lock.txt (pip constraints), so that a commit installs the same
# packages on every machine and on every day; it is set up again when
# setup.py, the lock or this file changed (a new venv that does not come out
# exactly as the lock says is an error: the lock is out of date with setup.py).
# uv installs them (faster than pip; it compiles the bytecode on every core
# as it installs): the version below, put into .venv/.uv by the venv's own pip
# from the package index. uv reads its own configuration (UV_DEFAULT_INDEX,
# uv.toml), not pip's; UNICYCLE_INSTALLER=pip installs the lock with pip
# instead (pip's index and configuration, the same versions).
# scripts/lock refreshes the lock.
# UNICYCLE_UNLOCKED=1: the newest versions that setup.py's ranges allow, into
# .venv-latest, upgraded at every use, and what differs from the lock is
# printed (drift seen before users see it).
# Override the location with UNICYCLE_VENV and the interpreter with PYTHON.
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
LOCK=$ROOT/requirements/lock.txt
EXTRAS=ros,test,tune,physics,analysis,view  # every extra of setup.py: the scripts set up everything
UNLOCKED=${UNICYCLE_UNLOCKED:-0}
if [ "$UNLOCKED" = 1 ]; then VENV=${UNICYCLE_VENV:-$ROOT/.venv-latest}; else VENV=${UNICYCLE_VENV:-$ROOT/.venv}; fi
if [ -z "${PYTHON:-}" ]; then
  # The ROS wheels (and the lock) are for CPython 3.11; prefer it where several exist.
  for candidate in python3.11 python3; do
    if command -v "$candidate" >/dev/null 2>&1; then PYTHON=$candidate; break; fi
  done
fi
if ! "${PYTHON:-python3}" -c 'import sys; sys.exit(sys.version_info < (3, 10))' 2>/dev/null; then
  echo "unicycle_control needs Python 3.10+ (3.11 for the ROS wheels); set PYTHON=/path/to/python3.11" >&2
  exit 2
fi

# The installed distributions as name==version lines (pip, setuptools
# included; the package itself, an editable install, left out), sorted.
_unicycle_freeze() {
  "$VENV/bin/python" -m pip freeze --all --exclude-editable | grep -v '^#' | LC_ALL=C sort -f
}
_unicycle_locked() {
  grep -v '^#' "$LOCK" | grep -v '^$' | LC_ALL=C sort -f
}

# pip installs without compiling; _unicycle_compile compiles the venv
# afterwards on every core at once (pip compiles one file at a time), and
# also what an install that skipped an already present package left out
# (uv's --compile-bytecode compiles all of site-packages so).
# The bytecode has to be there before the first import: where
# PYTHONDONTWRITEBYTECODE is set (as on many CI machines), Python never
# writes it, and every process would compile numpy, rclpy and the package
# again (about 0.7 s of CPU a process).
_UNICYCLE_PIP=(-m pip install --quiet --no-compile)
_unicycle_compile() {
  "$VENV/bin/python" -m compileall -q -j 0 "$@" >/dev/null \
    || echo "note: some modules of $* did not compile (see python -m compileall)" >&2
}

# uv, the one version this file names (a new one is a change of this file,
# so every venv is set up again with it); in the venv, not on PATH.
_UNICYCLE_UV_VERSION=0.13.15
_unicycle_uv() {
  UV=$VENV/.uv/bin/uv
  if [ "$("$UV" --version 2>/dev/null)" != "uv $_UNICYCLE_UV_VERSION" ]; then
    rm -rf "$VENV/.uv"
    "$VENV/bin/python" -m pip install --quiet --no-compile --target "$VENV/.uv" "uv==$_UNICYCLE_UV_VERSION" >&2 \
      || { echo "note: cannot install uv $_UNICYCLE_UV_VERSION from the package index" >&2; return 1; }
  fi
}
_unicycle_pip_lock() {
  "$VENV/bin/python" "${_UNICYCLE_PIP[@]}" -c "$LOCK" pip setuptools >&2
  "$VENV/bin/python" "${_UNICYCLE_PIP[@]}" -c "$LOCK" -e "$ROOT[$EXTRAS]" >&2
  _unicycle_compile "$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_path("purelib"))')"
}

_unicycle_make_venv() {
  if [ ! -x "$VENV/bin/python" ]; then
    "$PYTHON" -m venv "$VENV" || { echo "cannot create a venv: install python3-venv (apt-get install python3-venv)" >&2; exit 2; }
  fi
}

if [ "$UNLOCKED" = 1 ]; then
  echo "setting up $VENV with the newest versions setup.py allows ..." >&2
  _unicycle_make_venv
  rm -f "$VENV/.unicycle-installed"  # not the lock's
  "$VENV/bin/python" "${_UNICYCLE_PIP[@]}" --upgrade pip >&2
  # setuptools < 80: colcon-core needs it (the colcon route is tested).
  "$VENV/bin/python" "${_UNICYCLE_PIP[@]}" --upgrade "setuptools<80" >&2
  "$VENV/bin/python" "${_UNICYCLE_PIP[@]}" --upgrade --upgrade-strategy eager -e "$ROOT[$EXTRAS]" >&2
  if [ -f "$LOCK" ] && [ -z "${UNICYCLE_QUIET_DRIFT:-}" ]; then
    drift=$(diff <(_unicycle_locked) <(_unicycle_freeze) || true)
    if [ -n "$drift" ]; then
      echo "$VENV differs from requirements/lock.txt (< lock, > installed):" >&2
      echo "$drift" | grep '^[<>]' >&2
    else
      echo "$VENV holds exactly requirements/lock.txt" >&2
    fi
  fi
  _unicycle_compile "$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_path("purelib"))')"
else
  if [ ! -f "$LOCK" ]; then
    echo "no lock file $LOCK: make it with scripts/lock" >&2
    exit 2
  fi
  stamp="$VENV/.unicycle-installed"
  want=$(cat "$ROOT/setup.py" "$ROOT/scripts/_venv.sh" "$LOCK" | cksum | cut -d' ' -f1)
  if [ ! -x "$VENV/bin/python" ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
    echo "setting up $VENV from requirements/lock.txt (one time; about a minute) ..." >&2
    rm -f "$stamp"
    fresh=0; [ -x "$VENV/bin/python" ] || fresh=1
    _unicycle_make_venv
    # The lock pins pip and setuptools too (setuptools < 80: colcon-core needs
    # it); uv also builds the package's editable install with the lock's
    # setuptools (--build-constraint).
    # Where uv cannot install (e.g. an index that only pip's configuration
    # names), pip installs the same lock.
    if [ "${UNICYCLE_INSTALLER:-uv}" = pip ]; then
      _unicycle_pip_lock
    elif ! { _unicycle_uv && "$UV" pip install --quiet --python "$VENV/bin/python" --compile-bytecode \
               -c "$LOCK" --build-constraint "$LOCK" pip setuptools -e "$ROOT[$EXTRAS]" >&2; }; then
      echo "note: uv could not install the lock; installing it with pip (UNICYCLE_INSTALLER=pip skips uv)" >&2
      _unicycle_pip_lock
    fi
    drift=$(diff <(_unicycle_locked) <(_unicycle_freeze) || true)
    if [ -n "$drift" ]; then
      echo "$VENV does not hold exactly requirements/lock.txt (< lock, > installed):" >&2
      echo "$drift" | grep '^[<>]' >&2
      if [ "$fresh" = 1 ]; then
        echo "a new venv installs what the lock does not name: refresh the lock (scripts/lock)" >&2
        exit 2
      fi
      echo "note: left from before; remove $VENV to set up exactly the lock" >&2
    fi
    echo "$want" > "$stamp"
  fi
fi
# The package itself (an editable install: its modules are the checkout's),
# at every use: only what changed since is compiled again.
_unicycle_compile "$ROOT/unicycle_control"
export VENV ROOT
