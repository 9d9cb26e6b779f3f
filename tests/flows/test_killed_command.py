"""A stage command killed with SIGKILL takes the processes it started with it (flows/lifetime.py): the Prefect
server it started for itself and its pool's workers are gone within 10 s."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

CLI = [sys.executable, "-m", "cli"]


def descendants(pid: int) -> set[int]:
    """Every live process below ``pid`` (from /proc's children lists)."""
    found, frontier = set(), [pid]
    while frontier:
        for task in Path(f"/proc/{frontier.pop()}/task").glob("*"):
            try:
                children = {int(c) for c in (task / "children").read_text().split()}
            except OSError:
                continue
            frontier.extend(children - found)
            found |= children
    return found


def alive(pids: set[int]) -> set[int]:
    def running(pid: int) -> bool:
        try:
            return Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0] != "Z"
        except (OSError, IndexError):
            return False
    return {pid for pid in pids if running(pid)}


def _command_line(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def test_a_killed_stage_command_leaves_no_server_or_worker_alive(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "PREFECT_API_URL"}  # the command starts its own server
    victim = subprocess.Popen([*CLI, "stage", "rollouts", "--preset", "smoke", "--skill", "box_pickup", "--store",
                               str(tmp_path / "store")], cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 420
    started: set[int] = set()
    while True:  # until the server answers and the flow's worker pool has started
        assert victim.poll() is None and time.monotonic() < deadline, "the stage ended before it could be killed"
        started |= descendants(victim.pid)
        lines = [_command_line(pid) for pid in alive(started)]
        if any("server start" in line for line in lines) and sum("multiprocessing" in line for line in lines) >= 2:
            break
        time.sleep(0.5)
    time.sleep(2.0)
    started |= descendants(victim.pid)
    os.kill(victim.pid, signal.SIGKILL)  # the command alone: what it started must follow by itself
    victim.wait()
    deadline = time.monotonic() + 10
    while alive(started) and time.monotonic() < deadline:
        time.sleep(0.2)
    left = alive(started)
    for pid in left:  # do not leak them into the rest of the suite
        os.kill(pid, signal.SIGKILL)
    assert not left, [_command_line(pid) for pid in left]
