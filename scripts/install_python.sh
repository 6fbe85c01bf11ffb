#!/usr/bin/env bash
# Creates .venv at the repository root and installs gflab editable with its dev extras and the arm extras
# (realsense, ros, realman), so every test runs.
# torch is pinned to the local CPU wheel (2.13.0). sapien depends on opencv-python, whose cv2 would
# shadow opencv-python-headless; we remove it and reinstall the headless build last, so `import cv2`
# is the headless one.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-python3}
[ -x .venv/bin/python ] || $PY -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip >/dev/null
.venv/bin/python -m pip install -q "torch==2.13.0"
.venv/bin/python -m pip install -q -e ".[dev,realsense,ros,realman]"
if .venv/bin/python -m pip show opencv-python >/dev/null 2>&1; then
  .venv/bin/python -m pip uninstall -q -y opencv-python
fi
.venv/bin/python -m pip install -q --force-reinstall --no-deps opencv-python-headless
# gflab's own bytecode, as a non-editable install leaves it: where PYTHONDONTWRITEBYTECODE is set, an editable
# install would compile its modules again at every start (about 0.3 s of a `gflab grasp`). A module edited later is
# compiled from its source again (the cache records the source's time), so a stale cache is never used.
.venv/bin/python -m compileall -q gflab
.venv/bin/python -c "import cv2, torch, open3d, sapien, pinocchio, toppra, rerun; print('[gflab] python stack ok: torch', torch.__version__, 'cv2', cv2.__version__)"
