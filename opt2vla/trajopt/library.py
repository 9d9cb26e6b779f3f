"""The reference library: every (scene, force) case of a skill's grid solved, judged and tabulated.

Cases of one scene form a group solved in order of force with warm starts; groups are independent (the unit of
parallel work). Output: one row per knot (the library table) and one row per trajectory (the stats table).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import pyarrow as pa
from pydantic import BaseModel

from opt2vla.skills import get_skill
from opt2vla.trajopt import plans
from opt2vla.trajopt.robot import trajopt_robot
from opt2vla.trajopt.solve import Trajectory, solve_plan
from schemas.tables import KNOT_SCHEMA, STATS_SCHEMA
from schemas.to_generation import ToGenerationConfig
from schemas.trajopt import TrajOptConfig


@dataclass(frozen=True)
class Case:
    skill: str
    scene: BaseModel
    force_n: float
    stroke_angle_deg: float = 0.0
    duration_s: float | None = None  # the reference's length; None: the plan's default (the paper's)

    @property
    def scene_json(self) -> str:
        return self.scene.model_dump_json()

    @property
    def trajectory_id(self) -> str:
        key = json.dumps([self.skill, self.scene.model_dump(), self.force_n, self.stroke_angle_deg, self.duration_s],
                         sort_keys=True)
        return f"{self.skill}-{hashlib.sha256(key.encode()).hexdigest()[:12]}"

    def phases(self) -> list:
        length = {} if self.duration_s is None else {"duration_s": self.duration_s}
        return PLANS[self.skill](trajopt_robot(), self, **length)


PLANS: dict[str, Callable[..., list]] = {
    "wipe": lambda robot, case, **length: plans.wipe_plan(robot, case.scene, case.force_n, case.stroke_angle_deg,
                                                          **length),
    "shelf_push": lambda robot, case, **length: plans.shelf_plan(robot, case.scene, case.force_n, **length),
    "box_pickup": lambda robot, case, **length: plans.pickup_plan(robot, case.scene, case.force_n, **length),
}
"""Each skill's TO plan (``plans.py``): the one place the trajectory optimization knows a skill by name."""


def case_groups(config: ToGenerationConfig) -> list[list[Case]]:
    """The grid as groups of cases sharing a scene, each sorted by force (``Skill.grid_groups``)."""
    return [[Case(config.skill, group.scene, f, group.stroke_angle_deg, config.grid.duration_s) for f in group.forces_n]
            for group in get_skill(config.skill).grid_groups(config.grid)]


def solve_group(cases: list[Case], solver: TrajOptConfig) -> list[tuple[Case, Trajectory]]:
    """Solve one group in order of force, each case warm-started from the previous one."""
    robot = trajopt_robot()
    out: list[tuple[Case, Trajectory]] = []
    previous: Trajectory | None = None
    for case in cases:
        trajectory = solve_plan(robot, solver, case.phases(), warm=previous)
        out.append((case, trajectory))
        if trajectory.verdict["valid"]:
            previous = trajectory
    return out


def knot_rows(case: Case, traj: Trajectory) -> Iterator[dict]:
    for k in range(len(traj.t_s)):
        yield {
            "trajectory_id": case.trajectory_id, "skill": case.skill, "target_force_n": case.force_n,
            "scene_json": case.scene_json, "stroke_angle_deg": case.stroke_angle_deg, "knot": k,
            "t_s": float(traj.t_s[k]), "phase": traj.phase[k], "q": traj.q[k].tolist(), "v": traj.v[k].tolist(),
            "u": traj.u[k].tolist(), "hand_force_n": traj.hand_force_n[k].ravel().tolist(),
            "hand_normal_force_n": traj.hand_normal_force_n[k].tolist(),
            "hand_force_ref_n": traj.hand_force_ref_n[k].tolist(), "hand_in_contact": traj.hand_in_contact[k].tolist(),
            "foot_wrench": traj.foot_wrench[k].ravel().tolist(), "ee_pos": traj.ee_pos[k].ravel().tolist(),
        }


def stats_row(case: Case, traj: Trajectory) -> dict:
    v = traj.verdict
    return {
        "trajectory_id": case.trajectory_id, "skill": case.skill, "target_force_n": case.force_n,
        "scene_json": case.scene_json, "stroke_angle_deg": case.stroke_angle_deg, "valid": v["valid"],
        "reason": v["reason"], "converged": traj.converged, "iterations": traj.iterations, "solve_s": traj.solve_s,
        "cost": traj.cost, "n_knots": len(traj.t_s),
        **{k: v[k] for k in ("dynamics_residual", "torque_margin", "joint_limit_margin_rad", "foot_friction_margin_n",
                             "min_foot_normal_force_n", "grip_friction_margin_n", "max_hand_force_error_n",
                             "max_drag_error")},
    }


def tables(results: list[tuple[Case, Trajectory]]) -> tuple[pa.Table, pa.Table]:
    """The library table (valid trajectories only) and the stats table (all of them)."""
    knots = [row for case, traj in results if traj.verdict["valid"] for row in knot_rows(case, traj)]
    stats = [stats_row(case, traj) for case, traj in results]
    return pa.Table.from_pylist(knots, schema=KNOT_SCHEMA), pa.Table.from_pylist(stats, schema=STATS_SCHEMA)


def summary_stats(stats: pa.Table) -> dict:
    solve = np.asarray(stats.column("solve_s").to_pylist())
    valid = np.asarray(stats.column("valid").to_pylist())
    return {
        "trajectories": int(len(valid)),
        "valid": int(valid.sum()),
        "converged_valid_fraction": float(valid.mean()) if len(valid) else 0.0,
        "median_solve_s": float(np.median(solve)) if len(solve) else 0.0,
        "p95_solve_s": float(np.percentile(solve, 95)) if len(solve) else 0.0,
        "max_hand_force_error_n": float(max(stats.column("max_hand_force_error_n").to_pylist(), default=0.0)),
    }
