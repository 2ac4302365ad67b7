#!/usr/bin/env bash
# CI's smoke run on the other Python: sets up .venv312 with Python 3.12 (which
# gets the newest Drake wheel, 1.58; Python 3.11 stops at 1.51) through
# scripts/bootstrap.sh, then runs hover and barrel_identification for 1 s each
# into a temporary folder. Fails on a non-zero exit of either.
# $SMOKE_PYTHON: the interpreter (default: pyenv's newest 3.12, else python3.12);
# without one it prints why it skips and exits 0.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv312"
start=$SECONDS

py="${SMOKE_PYTHON:-}"
if [ -z "$py" ]; then
  for candidate in "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.12.*/bin/python; do
    [ -x "$candidate" ] && py="$candidate"
  done
fi
if [ -z "$py" ] && command -v python3.12 >/dev/null 2>&1; then
  py="$(command -v python3.12)"
fi
if [ -z "$py" ]; then
  echo "smoke_other_python: SKIPPED: no Python 3.12 found (pyenv install 3.12, or set SMOKE_PYTHON)" >&2
  exit 0
fi

PYTHON="$py" UUV_DRAKE_VENV="$VENV" bash "$ROOT/scripts/bootstrap.sh"
versions="$("$VENV/bin/python" -c 'import platform; from importlib.metadata import version
print("Python " + platform.python_version() + ", drake " + version("drake"))')"

out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
for scenario in hover barrel_identification; do
  echo "smoke_other_python: $versions: uuv-drake run $scenario --duration 1" >&2
  "$VENV/bin/uuv-drake" run "$scenario" --duration 1 --out "$out/$scenario"
done
echo "smoke_other_python: $versions: hover and barrel_identification ran ($((SECONDS - start)) s)" >&2
