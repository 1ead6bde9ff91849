#!/usr/bin/env bash
# One-time set-up on a fresh Debian machine (idempotent: a second run changes nothing and takes seconds):
#   1. the Debian GL packages MuJoCo needs to render headless (EGL / OSMesa);
#   2. a .venv made with Python 3.12 (LeRobot 0.6.1 needs >= 3.12);
#   3. an editable install of this package with its dev extras.
set -euo pipefail
cd "$(dirname "$0")/.."

GL_PACKAGES=(libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0 libosmesa6)
missing=()
for pkg in "${GL_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
done
if ((${#missing[@]})); then
  echo "[setup] installing Debian packages: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

find_python312() {
  # `python3.12` may be a pyenv shim that refuses to run when 3.12 is not the selected version.
  local candidates=(python3.12 /usr/bin/python3.12 /usr/local/bin/python3.12)
  if command -v pyenv >/dev/null 2>&1; then
    candidates+=("$(pyenv root)"/versions/3.12*/bin/python3.12)
  fi
  candidates+=("$HOME"/.pyenv/versions/3.12*/bin/python3.12)
  for py in "${candidates[@]}"; do
    if "$py" -c 'import sys; assert sys.version_info[:2] == (3, 12)' >/dev/null 2>&1; then
      echo "$py"; return 0
    fi
  done
  return 1
}

if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c 'import sys; assert sys.version_info[:2] == (3, 12)' 2>/dev/null; then
  PY=$(find_python312) || { echo "[setup] error: Python 3.12 not found: install python3.12 (LeRobot 0.6.1 needs >= 3.12)" >&2; exit 1; }
  echo "[setup] creating .venv with $PY"
  rm -rf .venv
  "$PY" -m venv .venv
  .venv/bin/python -m pip install -q --upgrade pip
fi

# Reinstall only when the dependencies changed (pip resolving the full set takes ~20 s even when satisfied).
stamp=.venv/.o2o-installed
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ] || ! .venv/bin/python -c 'import lerobot_o2o' 2>/dev/null; then
  echo "[setup] pip install -e .[dev] (first time: ~3 min, ~5.5 GB)"
  .venv/bin/python -m pip install -q -e ".[dev]"
  echo "$want" > "$stamp"
fi
echo "[setup] ready: $(.venv/bin/python --version), $(.venv/bin/python -c 'import lerobot, mujoco; print("lerobot", lerobot.__version__, "mujoco", mujoco.__version__)' 2>/dev/null)"
