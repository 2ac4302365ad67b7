#!/usr/bin/env bash
# Creates or reuses .venv, installs uuv_drake (editable, with the test extra)
# and the one Debian library Open3D needs. Sourced by run.sh and test.sh.
# $UUV_DRAKE_BROWSER=1 (test.sh sets it): also Debian's chromium, the browser
# tests/test_browser_replay.py opens recording.html in (skipped without it).
# $PYTHON: the interpreter that creates the venv (default python3);
# $UUV_DRAKE_VENV: the venv (default .venv), e.g. .venv312 for Python 3.12
# (scripts/smoke_other_python.sh).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${UUV_DRAKE_VENV:-$ROOT/.venv}"
PY="${PYTHON:-python3}"

if [ ! -x "$VENV/bin/python" ]; then
  "$PY" -m venv "$VENV"
fi
STAMP="$VENV/.uuv_drake_installed"
if [ ! -f "$STAMP" ] || [ "$ROOT/pyproject.toml" -nt "$STAMP" ]; then
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check -e "$ROOT[test]"
  touch "$STAMP"
fi

# Open3D's wheel links libusb-1.0 (and Drake's VTK renderer needs EGL);
# both come from Debian, not PyPI.
need=()
"$VENV/bin/python" -c "import open3d" >/dev/null 2>&1 || need+=(libusb-1.0-0)
ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1' || need+=(libegl1)
command -v dot >/dev/null 2>&1 || need+=(graphviz)
if [ ${#need[@]} -gt 0 ]; then
  if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
    echo "bootstrap: installing Debian packages: ${need[*]}" >&2
    apt-get update -qq >/dev/null
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null
  else
    echo "bootstrap: missing system packages; run: sudo apt-get install -y ${need[*]}" >&2
    exit 2
  fi
  "$VENV/bin/python" -c "import open3d" >/dev/null 2>&1 || {
    echo "bootstrap: open3d still fails to import; run: $VENV/bin/python -c 'import open3d'" >&2; exit 2; }
fi
if [ "${UUV_DRAKE_BROWSER:-0}" = "1" ] && ! command -v chromium >/dev/null 2>&1; then
  if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
    echo "bootstrap: installing Debian's chromium (the replay's browser test)" >&2
    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; } \
      >/dev/null 2>&1 || echo "bootstrap: chromium did not install; the browser test is skipped" >&2
  else
    echo "bootstrap: no chromium (sudo apt-get install -y chromium); the browser test is skipped" >&2
  fi
fi
export PATH="$VENV/bin:$PATH"
