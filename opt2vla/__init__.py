"""Opt2VLA: a force-aware humanoid data factory (the science; nothing here imports Prefect)."""

from opt2vla._gl import choose_backend as _choose_gl_backend

_choose_gl_backend()  # must run before the first ``import mujoco``

__version__ = "0.1.0"
