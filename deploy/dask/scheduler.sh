#!/usr/bin/env bash
# The Dask scheduler of a factory cluster. Run it on one machine; every worker and the machine that starts the
# flows (`opt2vla ... --cluster tcp://THIS_HOST:8786`) must reach its port.
#   deploy/dask/scheduler.sh                      # 0.0.0.0:8786
#   deploy/dask/scheduler.sh --port 0 --scheduler-file s.json   # any free port, written to s.json
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
DASK="${DASK:-$ROOT/.venv/bin/dask}"
exec "$DASK" scheduler --host "${DASK_HOST:-0.0.0.0}" --port "${DASK_PORT:-8786}" --no-dashboard "$@"
