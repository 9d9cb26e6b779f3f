"""The same G1 as a Pinocchio model, and the one place where MuJoCo and Pinocchio conventions are mapped.

Conventions (MuJoCo -> Pinocchio), for the free-flyer root:

* configuration: MuJoCo ``[p, qw, qx, qy, qz, joints]``; Pinocchio ``[p, qx, qy, qz, qw, joints]``;
* velocity: MuJoCo's linear part is in the world frame, Pinocchio's in the base (local) frame; both angular parts are
  local. With ``R`` the base rotation, ``v_pin = T v_mj`` where ``T = diag(R^T, I, I)``;
* so mass matrices relate by ``M_mj = T^T M_pin T`` and generalized forces by ``tau_mj = T^T tau_pin``.

Joint order matches (both follow the MJCF tree). Pinocchio reads the robot alone (its MJCF parser drops everything
after the first top-level body and actuator torque limits), flattened from the edited spec with ``MjSpec.to_xml``.
"""

from __future__ import annotations

import functools
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin

from opt2vla.robot import g1_constants as g1
from opt2vla.robot.model import build_robot_spec


@functools.cache
def build_pinocchio_model() -> pin.Model:
    """Pinocchio model of the edited G1; root joint named ``root_joint``, torque limits from the MuJoCo model."""
    spec = build_robot_spec()
    mj_model = spec.compile()
    with tempfile.TemporaryDirectory(prefix="g1_mjcf_") as tmp:
        path = Path(tmp) / "g1.xml"
        path.write_text(spec.to_xml())
        model = pin.buildModelFromMJCF(str(path))
    model.names[1] = g1.ROOT_JOINT
    names = tuple(model.names[2:])
    if names != g1.JOINT_NAMES:
        raise ValueError(f"Pinocchio joint order differs from MuJoCo's: {names}")
    limits = mj_model.jnt_actfrcrange[1:, 1]
    model.effortLimit = np.concatenate([np.zeros(6), limits])
    return model


def base_velocity_transform(q_mj: np.ndarray) -> np.ndarray:
    """``T`` with ``v_pin = T v_mj`` (nv x nv)."""
    nv = q_mj.shape[0] - 1
    T = np.eye(nv)
    T[:3, :3] = quat_wxyz_to_matrix(q_mj[3:7]).T
    return T


def quat_wxyz_to_matrix(quat_wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = quat_wxyz
    return pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()


def mj_to_pin_q(q_mj: np.ndarray) -> np.ndarray:
    q = q_mj.copy()
    q[3:7] = q_mj[[4, 5, 6, 3]]
    return q


def pin_to_mj_q(q_pin: np.ndarray) -> np.ndarray:
    q = q_pin.copy()
    q[3:7] = q_pin[[6, 3, 4, 5]]
    return q


def mj_to_pin_v(q_mj: np.ndarray, v_mj: np.ndarray) -> np.ndarray:
    return base_velocity_transform(q_mj) @ v_mj


def pin_to_mj_v(q_mj: np.ndarray, v_pin: np.ndarray) -> np.ndarray:
    return base_velocity_transform(q_mj).T @ v_pin
