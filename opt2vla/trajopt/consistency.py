"""Replay summaries: does a TO trajectory, executed open loop in MuJoCo, produce its forces and its task?"""

from __future__ import annotations

import numpy as np

from opt2vla.skills import box_pickup, get_skill, shelf_push, wipe
from opt2vla.trajopt.library import Case, solve_group
from opt2vla.trajopt.replay import Replay, replay
from schemas.trajopt import TrajOptConfig

HANDS_OF_SKILL = {"wipe": [1], "shelf_push": [1], "box_pickup": [0, 1]}
FINAL_WINDOW_S = 2.0


def skill_success(skill: str, scene, result: Replay) -> bool:
    data = result.data
    if skill == "box_pickup":
        box = data.body("pickup_box")
        return box_pickup_success_now(box.xpos, box.xquat, scene.table_height_m)
    if skill == "shelf_push":
        box = data.body("shelf_box")
        return shelf_push.shelf_push_success(box.xpos[None], box.xquat[None])
    in_contact = result.palm_force_n[:, 1] > 0.0
    return wipe.wipe_success(result.palm_pos[:, 1, :2], in_contact)


def box_pickup_success_now(pos: np.ndarray, quat: np.ndarray, table_top_z_m: float) -> bool:
    return box_pickup.box_pickup_success(pos[None], quat[None], table_top_z_m)


def replay_summary(skill: str, force_n: float, config: TrajOptConfig | None = None) -> dict:
    sk = get_skill(skill)
    case = Case(skill, sk.default_params(), force_n)
    ((_, trajectory),) = solve_group([case], config or TrajOptConfig())
    result = replay(skill, case.scene, trajectory)
    window = result.t_s > result.t_s[-1] - FINAL_WINDOW_S
    hands = HANDS_OF_SKILL[skill]
    measured = result.palm_force_n[window][:, hands]
    return {
        "skill": skill,
        "prescribed_force_n": force_n,
        "to_valid": bool(trajectory.verdict["valid"]),
        "measured_mean_force_n": float(measured.mean()),
        "measured_force_std_n": float(measured.std()),
        "mean_abs_error_n": float(np.abs(measured - force_n).mean()),
        "task_success": bool(skill_success(skill, case.scene, result)),
        "min_base_height_m": float(result.base_height_m.min()),
    }
