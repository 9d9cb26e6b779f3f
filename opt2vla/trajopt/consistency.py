"""Replay summaries: does a TO trajectory, executed open loop in MuJoCo, produce its forces and its task?"""

from __future__ import annotations

import numpy as np

from opt2vla.skills import get_skill
from opt2vla.trajopt.library import Case, solve_group
from opt2vla.trajopt.replay import Replay, replay
from schemas.trajopt import TrajOptConfig

FINAL_WINDOW_S = 2.0


def skill_success(skill: str, scene, result: Replay) -> bool:
    """The skill's success test on the replayed palm trace and the object's final pose."""
    sk = get_skill(skill)
    pose = None
    if sk.object_body is not None:
        body = result.data.body(sk.object_body)
        pose = np.concatenate([body.xpos, body.xquat])[None]
    return sk.success(scene.model_dump(), result.palm_pos, result.palm_force_n, pose)


def replay_summary(skill: str, force_n: float, config: TrajOptConfig | None = None) -> dict:
    sk = get_skill(skill)
    case = Case(skill, sk.default_params(), force_n)
    ((_, trajectory),) = solve_group([case], config or TrajOptConfig())
    result = replay(skill, case.scene, trajectory)
    window = result.t_s > result.t_s[-1] - FINAL_WINDOW_S
    hands = list(sk.evaluated_hands)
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
