"""Each skill's success test (the paper's appendix) applied to one episode's trace."""

from __future__ import annotations

import numpy as np

from opt2vla.skills.box_pickup import box_pickup_success
from opt2vla.skills.shelf_push import shelf_push_success
from opt2vla.skills.wipe import wipe_success

EVALUATED_HANDS: dict[str, list[int]] = {"wipe": [1], "shelf_push": [1], "box_pickup": [0, 1]}
"""The hands whose contact force is scored (0 left, 1 right)."""
OBJECT_BODY: dict[str, str] = {"box_pickup": "pickup_box", "shelf_push": "shelf_box"}
CONTACT_THRESHOLD_N = 0.5
"""A palm touches when its normal force exceeds this (the appendix's contact test)."""


def trace_success(skill: str, scene: dict, ee_pos: np.ndarray, palm_force_n: np.ndarray,
                  object_pose: np.ndarray | None) -> bool:
    """``ee_pos`` (T, 4, 3) world, ``palm_force_n`` (T, 2), ``object_pose`` (T, 7) position + w, x, y, z quaternion
    of the skill's object (None for wipe)."""
    if len(ee_pos) == 0:
        return False
    if skill == "box_pickup":
        return box_pickup_success(object_pose[:, :3], object_pose[:, 3:], scene["table_height_m"])
    if skill == "shelf_push":
        return shelf_push_success(object_pose[:, :3], object_pose[:, 3:])
    hand = EVALUATED_HANDS[skill][0]
    return wipe_success(ee_pos[:, hand, :2], palm_force_n[:, hand] > CONTACT_THRESHOLD_N)
