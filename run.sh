#!/usr/bin/env bash
# The main job: sets up .venv if needed, then `uuv-drake run` (default scenario
# barrel_cleaning). Extra arguments go to `uuv-drake run`.
set -euo pipefail
source "$(cd "$(dirname "$0")" && pwd)/scripts/bootstrap.sh"
exec uuv-drake run "$@"
