"""The TO reference library at control rate: every valid trajectory of a library table, in MuJoCo conventions,
sampled for many environments at once.

Knots are uniform in time (the TO's knot spacing); between knots the references are linear (quaternions: normalized
linear interpolation, adequate at 40 ms spacing); past the end they hold the last knot. Conventions are converted
once here: base quaternion w, x, y, z and base linear velocity in the world frame (MuJoCo's free joint), angular
velocity in the base frame.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from opt2vla.geometry import quat_to_matrix
from opt2vla.robot import g1_constants as g1

ARM_JOINT_IDS = np.array([g1.JOINT_NAMES.index(j) for j in g1.ARM_JOINT_NAMES])


@dataclass(frozen=True)
class ReferenceSample:
    """References of N environments at their current times (arrays with a leading N axis)."""

    base_pos: np.ndarray  # (N, 3)
    base_quat: np.ndarray  # (N, 4) w, x, y, z
    base_lin_vel_world: np.ndarray  # (N, 3)
    base_ang_vel_local: np.ndarray  # (N, 3)
    joint_pos: np.ndarray  # (N, 29)
    joint_vel: np.ndarray  # (N, 29)
    joint_torque: np.ndarray  # (N, 29)
    ee_pos: np.ndarray  # (N, 4, 3) left palm, right palm, left foot, right foot
    contact_force_n: np.ndarray  # (N, 2) left, right palm normal force
    hand_in_contact: np.ndarray  # (N, 2) bool

    @property
    def arm_torque(self) -> np.ndarray:
        return self.joint_torque[:, ARM_JOINT_IDS]


class ReferenceLibrary:
    """All valid trajectories of one skill's library table, padded to a common length."""

    def __init__(self, table: pa.Table):
        if table.num_rows == 0:
            raise ValueError("the reference library table has no trajectories")
        ids = np.asarray(table.column("trajectory_id").to_pylist())
        self.trajectory_ids = list(dict.fromkeys(ids))
        first_rows = [int(np.flatnonzero(ids == tid)[0]) for tid in self.trajectory_ids]
        self.target_force_n = np.asarray(table.column("target_force_n").to_pylist())[first_rows]
        self.scenes = [json.loads(table.column("scene_json")[i].as_py()) for i in first_rows]
        self.stroke_angles_deg = np.asarray(table.column("stroke_angle_deg").to_pylist(), dtype=float)[first_rows]
        t = np.asarray(table.column("t_s").to_pylist())
        self.knot_dt_s = float(np.median(np.diff(t[ids == self.trajectory_ids[0]])))
        columns = {name: np.asarray(table.column(name).to_pylist(), dtype=float)
                   for name in ("q", "v", "u", "hand_force_ref_n", "ee_pos")}
        contact = np.asarray(table.column("hand_in_contact").to_pylist(), dtype=bool)
        lengths = [int((ids == tid).sum()) for tid in self.trajectory_ids]
        self.n_knots = np.array(lengths)
        n, k_max = len(self.trajectory_ids), max(lengths)

        def padded(values: np.ndarray) -> np.ndarray:
            out = np.empty((n, k_max, *values.shape[1:]), dtype=values.dtype)
            for i, tid in enumerate(self.trajectory_ids):
                rows = values[ids == tid]
                out[i, : len(rows)] = rows
                out[i, len(rows):] = rows[-1]
            return out

        q, v = padded(columns["q"]), padded(columns["v"])
        self._base_pos = q[..., 0:3]
        self._base_quat = q[..., [6, 3, 4, 5]]  # Pinocchio x, y, z, w -> MuJoCo w, x, y, z
        self._base_lin_vel_world = np.einsum("nkij,nkj->nki", quat_to_matrix(self._base_quat), v[..., 0:3])
        self._base_ang_vel = v[..., 3:6]
        self._joint_pos, self._joint_vel = q[..., 7:], v[..., 6:]
        self._joint_torque = padded(columns["u"])
        self._ee_pos = padded(columns["ee_pos"]).reshape(n, k_max, 4, 3)
        self._force = padded(columns["hand_force_ref_n"])
        self._contact = padded(contact)

    def __len__(self) -> int:
        return len(self.trajectory_ids)

    def duration_s(self, index: np.ndarray) -> np.ndarray:
        return (self.n_knots[index] - 1) * self.knot_dt_s

    def _interpolation(self, index: np.ndarray, t_s: np.ndarray) -> tuple[
            np.ndarray, np.ndarray, np.ndarray, np.ndarray, Callable[[np.ndarray], np.ndarray]]:
        """The knots around times ``t_s`` (N,) of trajectories ``index`` (N,), their weight, and a linear
        interpolation of any padded per-knot array (the last knot is held after the end)."""
        index = np.asarray(index)
        position = np.clip(np.asarray(t_s, dtype=float) / self.knot_dt_s, 0.0, self.n_knots[index] - 1.0)
        k0 = np.minimum(np.floor(position).astype(int), self.n_knots[index] - 1)
        k1 = np.minimum(k0 + 1, self.n_knots[index] - 1)
        w = (position - k0)

        def lerp(values: np.ndarray) -> np.ndarray:
            a, b = values[index, k0], values[index, k1]
            return a + (b - a) * w.reshape(-1, *([1] * (a.ndim - 1)))

        return index, k0, k1, w, lerp

    def ee_pos(self, index: np.ndarray, t_s: np.ndarray) -> np.ndarray:
        """The end-effector references (N, 4, 3) of trajectories ``index`` at times ``t_s``."""
        return self._interpolation(index, t_s)[-1](self._ee_pos)

    def sample(self, index: np.ndarray, t_s: np.ndarray) -> ReferenceSample:
        """References of trajectories ``index`` (N,) at times ``t_s`` (N,)."""
        index, k0, k1, w, lerp = self._interpolation(index, t_s)
        quat = lerp(self._base_quat)
        return ReferenceSample(
            base_pos=lerp(self._base_pos),
            base_quat=quat / np.linalg.norm(quat, axis=-1, keepdims=True),
            base_lin_vel_world=lerp(self._base_lin_vel_world),
            base_ang_vel_local=lerp(self._base_ang_vel),
            joint_pos=lerp(self._joint_pos),
            joint_vel=lerp(self._joint_vel),
            joint_torque=lerp(self._joint_torque),
            ee_pos=lerp(self._ee_pos),
            contact_force_n=lerp(self._force),
            hand_in_contact=self._contact[index, np.where(w < 0.5, k0, k1)],
        )
