# Sourced by the scripts in this folder: make sure a virtual environment with
# the package, the ROS 2 Jazzy wheels and the test tools exists, and export
# VENV. Re-installs only when setup.py changed. Override the location with
# UNICYCLE_VENV and the interpreter with PYTHON.
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
VENV=${UNICYCLE_VENV:-$ROOT/.venv}
if [ -z "${PYTHON:-}" ]; then
  # The ROS wheels are built for CPython 3.11; prefer it where several exist.
  for candidate in python3.11 python3; do
    if command -v "$candidate" >/dev/null 2>&1; then PYTHON=$candidate; break; fi
  done
fi
if ! "${PYTHON:-python3}" -c 'import sys; sys.exit(sys.version_info < (3, 10))' 2>/dev/null; then
  echo "unicycle_control needs Python 3.10+ (3.11 for the ROS wheels); set PYTHON=/path/to/python3.11" >&2
  exit 2
fi
stamp="$VENV/.unicycle-installed"
want=$(cat "$ROOT/setup.py" "$ROOT/scripts/_venv.sh" | cksum | cut -d' ' -f1)
if [ ! -x "$VENV/bin/python" ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "setting up $VENV (one time; about a minute) ..." >&2
  if [ ! -x "$VENV/bin/python" ]; then
    "$PYTHON" -m venv "$VENV" || { echo "cannot create a venv: install python3-venv (apt-get install python3-venv)" >&2; exit 2; }
  fi
  "$VENV/bin/python" -m pip install --quiet --upgrade pip >&2
  # setuptools < 80: colcon-core needs it (the colcon route is tested).
  "$VENV/bin/python" -m pip install --quiet "setuptools<80" >&2
  "$VENV/bin/python" -m pip install --quiet -e "$ROOT[ros,test,tune]" >&2
  echo "$want" > "$stamp"
fi
export VENV ROOT
