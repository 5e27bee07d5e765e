#!/usr/bin/env bash
# Set up everything los_mpc_guidance needs, from a fresh clone: the virtual environment in .venv/
# (pinned requirements.txt) and the colcon build in build/ install/ log/. Idempotent and fast
# when already done: it reinstalls only when requirements.txt changed, and rebuilds only when
# the package's sources are newer than the install.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$here"
py=${PYTHON:-python3}
stamp=.venv/.requirements.sha256
want=$(sha256sum requirements.txt | cut -d' ' -f1)
if [ ! -x .venv/bin/python ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "[setup] creating .venv and installing requirements.txt (about 1 minute the first time)"
  "$py" -m venv .venv
  .venv/bin/python -m pip install --quiet --disable-pip-version-check --upgrade "pip==26.3"
  .venv/bin/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
  echo "$want" > "$stamp"
fi
# colcon build (the real ROS 2 layout: install/los_mpc_guidance/lib/los_mpc_guidance/<exe>)
# a stamp file of its own (a regular file: install/.../package.xml is a symlink to the tracked
# package.xml under --symlink-install, so touching it made every start look out of date)
stamp_build=install/.lmg_build_stamp
newest_src=$(find setup.py setup.cfg package.xml resource config launch los_mpc_guidance examples -type f \
  -not -path "*/__pycache__/*" -not -name "*.pyc" \
  -newer "$stamp_build" 2>/dev/null | head -n 1 || true)
if [ ! -f install/los_mpc_guidance/share/los_mpc_guidance/package.xml ] || [ ! -f "$stamp_build" ] \
    || [ -n "$newest_src" ]; then
  echo "[setup] colcon build"
  mkdir -p log
  (
    export PATH="$here/.venv/bin:$PATH"
    export AMENT_PREFIX_PATH="$here/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
    colcon --log-base log build --symlink-install --base-paths "$here" "$here/examples" --build-base build --install-base install >"$here/log/colcon_build.txt" 2>&1 \
      || { echo "[setup] colcon build failed; see log/colcon_build.txt" >&2; cat "$here/log/colcon_build.txt" >&2; exit 1; }
  )
  touch "$stamp_build"
fi
