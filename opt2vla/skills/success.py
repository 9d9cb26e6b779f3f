"""Each skill's success test (the paper's appendix) applied to one episode's trace."""

from __future__ import annotations

import numpy as np

from opt2vla.skills import get_skill
from opt2vla.skills.scene import CONTACT_THRESHOLD_N

__all__ = ["CONTACT_THRESHOLD_N", "evaluated_hands", "trace_success"]


def evaluated_hands(skill: str) -> list[int]:
    """The hands whose contact force is scored (0 left, 1 right)."""
    return list(get_skill(skill).evaluated_hands)


def trace_success(skill: str, scene: dict, ee_pos: np.ndarray, palm_force_n: np.ndarray,
                  object_pose: np.ndarray | None) -> bool:
    """``ee_pos`` (T, 4, 3) world, ``palm_force_n`` (T, 2), ``object_pose`` (T, 7) position + w, x, y, z quaternion
    of the skill's object (None for a skill that moves none); an empty trace fails."""
    if len(ee_pos) == 0:
        return False
    return get_skill(skill).success(scene, ee_pos, palm_force_n, object_pose)
