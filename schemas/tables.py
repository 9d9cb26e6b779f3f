"""Arrow schemas of the artifact tables."""

from __future__ import annotations

import pyarrow as pa

KNOT_SCHEMA = pa.schema([
    ("trajectory_id", pa.string()),
    ("skill", pa.string()),
    ("target_force_n", pa.float64()),
    ("scene_json", pa.string()),
    ("stroke_angle_deg", pa.float64()),
    ("knot", pa.int32()),
    ("t_s", pa.float64()),
    ("phase", pa.string()),
    ("q", pa.list_(pa.float64())),
    ("v", pa.list_(pa.float64())),
    ("u", pa.list_(pa.float64())),
    ("hand_force_n", pa.list_(pa.float64(), 6)),
    ("hand_normal_force_n", pa.list_(pa.float64(), 2)),
    ("hand_force_ref_n", pa.list_(pa.float64(), 2)),
    ("hand_in_contact", pa.list_(pa.bool_(), 2)),
    ("foot_wrench", pa.list_(pa.float64(), 12)),
    ("ee_pos", pa.list_(pa.float64(), 12)),
])
"""One row per knot of a valid trajectory. q, v are Pinocchio's layout (base xyz, quaternion xyzw, 29 joints);
hand_force_n is the force on each hand's contact face, world frame (left x, y, z, right x, y, z: the normal force and a
sliding face's drag), hand_normal_force_n and hand_force_ref_n its and the prescribed component along the contact
normal (left, right); ee_pos is left palm, right palm, left foot, right
foot (x, y, z each); foot wrenches are world-aligned (force, torque) per foot."""

STATS_SCHEMA = pa.schema([
    ("trajectory_id", pa.string()),
    ("skill", pa.string()),
    ("target_force_n", pa.float64()),
    ("scene_json", pa.string()),
    ("stroke_angle_deg", pa.float64()),
    ("valid", pa.bool_()),
    ("reason", pa.string()),
    ("converged", pa.bool_()),
    ("iterations", pa.int32()),
    ("solve_s", pa.float64()),
    ("cost", pa.float64()),
    ("n_knots", pa.int32()),
    ("dynamics_residual", pa.float64()),
    ("torque_margin", pa.float64()),
    ("joint_limit_margin_rad", pa.float64()),
    ("foot_friction_margin_n", pa.float64()),
    ("min_foot_normal_force_n", pa.float64()),
    ("grip_friction_margin_n", pa.float64()),
    ("max_hand_force_error_n", pa.float64()),
    ("max_drag_error", pa.float64()),
])
