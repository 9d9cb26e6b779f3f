"""`opt2vla serve` in a subprocess for the tests that use the served deployments (API, browser, schedules)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
import urllib.request
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from flows.server import free_port

DEPLOYMENTS = {"factory", "to_generation", "fct_training", "rollouts", "release", "vla_training", "vla_evaluation",
               "paper_comparison"}


@dataclass(frozen=True)
class Served:
    ui: str  # http://127.0.0.1:PORT
    api: str  # .../api
    env: dict[str, str]  # the environment a client process needs (its own PREFECT_HOME)

    def post(self, path: str, body: dict) -> list | dict:
        request = urllib.request.Request(f"{self.api}/{path}", data=json.dumps(body).encode(), method="POST",
                                         headers={"Content-Type": "application/json"})
        with urllib.request.urlopen(request, timeout=10) as response:
            return json.load(response)

    def get(self, path: str) -> dict:
        with urllib.request.urlopen(f"{self.api}/{path}", timeout=10) as response:
            return json.load(response)


def wait_for(predicate: Callable[[], object], timeout_s: float, what: str, poll_s: float = 0.5) -> object:
    """Poll ``predicate`` every ``poll_s`` until it returns something truthy; return that."""
    deadline = time.monotonic() + timeout_s
    while not (value := predicate()):
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out waiting for {what}")
        time.sleep(poll_s)
    return value


@contextlib.contextmanager
def serve(tmp_path: Path, preset: str, store: Path, schedule: str = "off",
          server_settings: dict[str, str] | None = None) -> Iterator[Served]:
    """Run ``opt2vla serve`` (its own Prefect server and every deployment) until the block ends; ``server_settings``
    are ``PREFECT_*`` settings for the server and the served process."""
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")}
    env["PREFECT_HOME"] = str(tmp_path / "prefect")
    env.update(server_settings or {})
    process = subprocess.Popen(
        [sys.executable, "-m", "cli", "serve", "--port", str(port), "--schedule", schedule,
         "--preset", preset, "--store", str(store)],
        env=env, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )
    served = Served(f"http://127.0.0.1:{port}", f"http://127.0.0.1:{port}/api", env)

    def all_served() -> bool:
        try:
            return {d["name"] for d in served.post("deployments/filter", {})} >= DEPLOYMENTS
        except OSError:
            return False

    try:
        wait_for(all_served, 180, "the deployments to be served")
        yield served
    finally:
        # SIGTERM, not SIGINT: a process started in the background by a non-interactive shell (CI, `make test &`)
        # ignores SIGINT, so serve lived on to the SIGKILL below and left its Prefect server (a session of its own)
        # running, and scheduling, for the rest of the suite
        os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    wait_for(lambda: not _answers(served), 30, "the served Prefect server to stop with `opt2vla serve`")


def _answers(served: Served) -> bool:
    try:
        served.get("health")
        return True
    except OSError:
        return False
