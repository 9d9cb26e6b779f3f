"""A real Dask cluster on this machine, started by the recipe's own scripts (``deploy/dask/scheduler.sh``,
``deploy/dask/worker.sh``) as separate processes on loopback: for the benchmark and the tests of ``--cluster``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parents[1]


RECIPE = PROJECT_ROOT / "deploy" / "dask"


def _recipe_env() -> dict[str, str]:
    """The scripts run this interpreter's ``dask``."""
    return {**os.environ, "DASK": str(Path(sys.executable).with_name("dask"))}


@dataclass
class LoopbackCluster:
    address: str
    scheduler_file: Path
    workers: list[subprocess.Popen] = field(default_factory=list)

    def add_worker(self, timeout_s: float = 60.0) -> subprocess.Popen:
        """Start one worker process (``worker.sh``: one thread, OMP_NUM_THREADS=1, the project on PYTHONPATH) and
        wait until the scheduler sees it."""
        worker = subprocess.Popen(["bash", str(RECIPE / "worker.sh"), self.address, "--nworkers", "1", "--host",
                                   "127.0.0.1"], env=_recipe_env(), stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL, start_new_session=True)
        self.workers.append(worker)
        self.wait_for_workers(len(self.workers), timeout_s)
        return worker

    def wait_for_workers(self, n: int, timeout_s: float = 60.0) -> None:
        from distributed import Client

        with Client(self.address, timeout=timeout_s) as client:
            client.wait_for_workers(n, timeout=timeout_s)


@contextmanager
def loopback_cluster(workers: int = 1, timeout_s: float = 60.0) -> Iterator[LoopbackCluster]:
    """A scheduler on a free loopback port and ``workers`` worker processes; all stopped on exit."""
    with tempfile.TemporaryDirectory(prefix="dask_") as tmp:
        scheduler_file = Path(tmp) / "scheduler.json"
        scheduler = subprocess.Popen(["bash", str(RECIPE / "scheduler.sh"), "--scheduler-file", str(scheduler_file)],
                                     env={**_recipe_env(), "DASK_HOST": "127.0.0.1", "DASK_PORT": "0"},
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        cluster = None
        try:
            cluster = LoopbackCluster(_scheduler_address(scheduler, scheduler_file, timeout_s), scheduler_file)
            for _ in range(workers):
                cluster.add_worker(timeout_s)
            yield cluster
        finally:
            for process in [*(cluster.workers if cluster else []), scheduler]:
                try:
                    os.killpg(process.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
            for process in [*(cluster.workers if cluster else []), scheduler]:
                try:
                    process.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    os.killpg(process.pid, signal.SIGKILL)


def _scheduler_address(scheduler: subprocess.Popen, scheduler_file: Path, timeout_s: float) -> str:
    """The address the scheduler wrote to its file (read again until the file is complete JSON)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return json.loads(scheduler_file.read_text())["address"]
        except (FileNotFoundError, json.JSONDecodeError, KeyError):
            if scheduler.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("the Dask scheduler did not start") from None
            time.sleep(0.1)
