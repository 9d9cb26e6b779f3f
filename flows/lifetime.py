"""Processes that die with the command that started them.

A stage command starts a Prefect server (in a session of its own, so a Ctrl-C of the terminal reaches it only
through the command's orderly stop) and a pool of worker processes. Killed with SIGKILL, the command cannot stop
them, and they ran on: the server for good, a worker until its task ended. Linux's parent-death signal has the
kernel send them SIGTERM when the command's process is gone; elsewhere this is a no-op.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

_PR_SET_PDEATHSIG = 1


def die_with_parent(parent_pid: int | None = None) -> None:
    """Ask the kernel to send this process SIGTERM when its parent exits. Called in the child (as a ``Popen``
    ``preexec_fn`` or a pool ``initializer``); ``parent_pid``, when given, closes the race of a parent that died
    before the call: the process then ends at once."""
    if not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if parent_pid is not None and os.getppid() != parent_pid:
        os.kill(os.getpid(), signal.SIGTERM)
