#!/usr/bin/env bash
# Refreshes docs/images/dashboard.png and docs/images/viewer.png from the browser tests (real Chromium).
set -euo pipefail
cd "$(dirname "$0")/.."
TSNAV_SCREENSHOTS=docs/images MUJOCO_GL=egl python -m pytest tests/services/dashboard/test_browser.py -q
