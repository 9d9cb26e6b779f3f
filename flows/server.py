"""A local Prefect server for multi-process runs.

Prefect's ephemeral mode starts a temporary server in every process (each process-pool worker included: a 2-worker
map took 63 s instead of 17 s), so the CLI starts one server on a free loopback port when ``PREFECT_API_URL`` is
unset, points every process at it, and stops it afterwards.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path

from flows.lifetime import die_with_parent
from storage.atomic import process_alive

STARTUP_TIMEOUT_S = 120.0
SERVED = "served.json"
"""``opt2vla serve`` records its server here (in its Prefect home) while it runs, so a stage command started beside
it runs on that server, and shows in its UI, instead of starting one of its own (25-55 s)."""


def prefect_environment(home: Path) -> dict[str, str]:
    """Settings shared by the server, the CLI and its workers: state under ``home``, no telemetry."""
    return {
        "PREFECT_HOME": str(home),
        "PREFECT_SERVER_ANALYTICS_ENABLED": "false",
        "PREFECT_LOGGING_TO_API_WHEN_MISSING_FLOW": "ignore",
        "PREFECT_RESULTS_PERSIST_BY_DEFAULT": "false",
        "PREFECT_LOCAL_STORAGE_PATH": str(home / "results"),
        "PREFECT_RESULTS_LOCAL_STORAGE_PATH": str(home / "results"),
    }


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _healthy(url: str) -> bool:
    try:
        with urllib.request.urlopen(f"{url}/health", timeout=2) as response:
            return response.status == 200
    except (urllib.error.URLError, OSError):
        return False


@contextlib.contextmanager
def prefect_server(home: Path, port: int | None = None, host: str = "127.0.0.1") -> Iterator[str]:
    """Yield the API URL of a running server: the user's (``PREFECT_API_URL``) or one started here."""
    home.mkdir(parents=True, exist_ok=True)
    os.environ.update({k: v for k, v in prefect_environment(home).items() if k not in os.environ})
    if os.environ.get("PREFECT_API_URL"):
        yield os.environ["PREFECT_API_URL"]
        return
    port = port or free_port()
    url = f"http://{host}:{port}/api"
    with _terminated_as_exit(), (home / "server.log").open("ab") as log:
        server = subprocess.Popen(
            [str(Path(sys.executable).parent / "prefect"), "server", "start", "--host", host, "--port", str(port)],
            stdout=log, stderr=subprocess.STDOUT, env={**os.environ, "PREFECT_UI_API_URL": url},
            start_new_session=True, preexec_fn=functools.partial(die_with_parent, os.getpid()),
        )
        try:
            deadline = time.monotonic() + STARTUP_TIMEOUT_S
            while not _healthy(url):
                if server.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"the Prefect server did not start on {host}:{port}; see {home / 'server.log'}")
                time.sleep(0.5)
            os.environ["PREFECT_API_URL"] = url  # for worker processes
            with _settings(url):  # for this process, where Prefect may have read its settings already
                yield url
        finally:
            _drain_logs()
            os.environ.pop("PREFECT_API_URL", None)
            _stop(server)


@contextlib.contextmanager
def recorded_as_served(home: Path, api: str) -> Iterator[None]:
    """While the block runs, ``home/served.json`` names ``api`` and this process (``running_served``)."""
    path = home / SERVED
    path.write_text(json.dumps({"api": api, "pid": os.getpid()}))
    try:
        yield
    finally:
        path.unlink(missing_ok=True)


def running_served(home: Path) -> str | None:
    """The API URL of an ``opt2vla serve`` running from ``home`` (its process alive, its server healthy), else None."""
    try:
        served = json.loads((home / SERVED).read_text())
        if not process_alive(int(served["pid"])):
            return None
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return served["api"] if isinstance(served.get("api"), str) and _healthy(served["api"]) else None


@contextlib.contextmanager
def _terminated_as_exit() -> Iterator[None]:
    """While the server runs, SIGTERM raises SystemExit in the main thread, so that a terminated command (`opt2vla
    serve` stopped by a supervisor, a stage killed by its user) stops the server it started: by default SIGTERM
    ends Python without unwinding, and the server, in a session of its own, ran on. (Prefect's runner replaces
    this handler with its own graceful stop once it has started, which also unwinds to here.)"""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _exit)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _exit(signum: int, _frame: object) -> None:
    raise SystemExit(128 + signum)


@contextlib.contextmanager
def _settings(url: str) -> Iterator[None]:
    from prefect.settings import PREFECT_API_URL, temporary_settings

    with temporary_settings(updates={PREFECT_API_URL: url}):
        yield


def _drain_logs() -> None:
    """Send the logs still queued for the API before the server goes away."""
    if "prefect.logging.handlers" in sys.modules:
        from prefect.logging.handlers import APILogWorker

        APILogWorker.drain_all(timeout=5)


def _stop(server: subprocess.Popen) -> None:
    """Stop the server and the workers it started (its own process group). SIGTERM first: a server started from a
    process that ignores SIGINT (any background job of a non-interactive shell: CI, ``make test &``, ``nohup``)
    inherits that, and SIGINT then only cost 10 s, enough for ``opt2vla serve``'s own stop to be cut short."""
    for sig, wait_s in ((signal.SIGTERM, 10), (signal.SIGKILL, 5)):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(server.pid, sig)
        try:
            server.wait(timeout=wait_s)
            return
        except subprocess.TimeoutExpired:
            continue
