#!/usr/bin/env bash
# Slow tests and the benchmarks (they print figures; nothing here is timed in CI).
set -euo pipefail
source "$(cd "$(dirname "$0")/.." && pwd)/scripts/bootstrap.sh"
cd "$ROOT"
python -m pytest -q -m slow "$@" || [ $? -eq 5 ]
python benchmarks/realtime.py
python benchmarks/identification.py --quick
python benchmarks/force_error_sources.py
