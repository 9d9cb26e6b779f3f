#!/usr/bin/env bash
# A Dask worker of a factory cluster, on a machine with a clone of this repository set up by `make install`.
#   PREFECT_API_URL=http://PREFECT_HOST:4200/api \
#   AWS_ENDPOINT_URL_S3=http://S3_HOST:8333 AWS_ACCESS_KEY_ID=... AWS_SECRET_ACCESS_KEY=... \
#   deploy/dask/worker.sh tcp://SCHEDULER_HOST:8786 [--nworkers N]
# Each worker process runs one task at a time with one OpenMP thread (a TO solve or a rollout shard uses one core),
# so --nworkers defaults to the number of cores. The tasks report to the Prefect server at PREFECT_API_URL and
# read and write the shared S3 store with the AWS_* settings; the project root goes first on PYTHONPATH (a Dask
# worker's own folder holds a `storage/` spill folder that would hide the project's `storage` package).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
DASK="${DASK:-$ROOT/.venv/bin/dask}"
SCHEDULER="${1:?usage: worker.sh tcp://SCHEDULER_HOST:8786 [dask worker options]}"
shift
export OMP_NUM_THREADS=1
export PYTHONPATH="$ROOT${PYTHONPATH:+:$PYTHONPATH}"
exec "$DASK" worker "$SCHEDULER" --nworkers "${DASK_WORKERS:-$(nproc)}" --nthreads 1 --no-dashboard "$@"
