"""Chooses MuJoCo's OpenGL backend before ``mujoco`` is imported: EGL (Mesa llvmpipe on CPU-only machines), falling
back to OSMesa when EGL cannot create a context. ``MUJOCO_GL`` set by the user is respected."""

from __future__ import annotations

import os
import subprocess
import sys

_PROBE = "import mujoco; c = mujoco.GLContext(8, 8); c.make_current(); c.free()"


def _works(backend: str) -> bool:
    env = {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}
    try:
        done = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return done.returncode == 0


def choose_backend() -> str:
    if os.environ.get("MUJOCO_GL"):
        return os.environ["MUJOCO_GL"]
    backend = "egl" if _works("egl") else "osmesa"
    os.environ["MUJOCO_GL"] = backend  # inherited by worker processes, which then skip the probe
    os.environ.setdefault("PYOPENGL_PLATFORM", backend)
    return backend
