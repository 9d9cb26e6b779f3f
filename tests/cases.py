"""Short references for tests: each skill's plan at the smoke preset's length (one double stroke, 2 s holds), so
that a test that does not study the task's length does not pay for the paper's 15-20 s episodes."""

from __future__ import annotations

from schemas.presets import PRESETS


def short_s(skill: str) -> float:
    """The smoke preset's reference length for ``skill`` (s)."""
    return PRESETS["smoke"].to_generation[skill].grid.duration_s
