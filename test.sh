#!/usr/bin/env bash
# The test suite: sets up .venv if needed, then pytest (slow cases excluded;
# they run with benchmarks/run_slow.sh). "No tests ran" (exit 5) fails.
set -euo pipefail
export UUV_DRAKE_BROWSER=1
source "$(cd "$(dirname "$0")" && pwd)/scripts/bootstrap.sh"
cd "$ROOT"
set +e
python -m pytest -q "$@"
rc=$?
set -e
if [ "$rc" = "5" ]; then echo "test.sh: no tests ran" >&2; exit 1; fi
exit "$rc"
