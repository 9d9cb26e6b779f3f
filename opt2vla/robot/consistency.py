"""MuJoCo vs Pinocchio on the same G1: mass matrix, gravity torques and end-effector positions agree."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin

from opt2vla.robot import g1_constants as g1
from opt2vla.robot.model import build_robot_spec
from opt2vla.robot.pinocchio_model import base_velocity_transform, build_pinocchio_model, mj_to_pin_q


def random_configuration(model: mujoco.MjModel, rng: np.random.Generator) -> np.ndarray:
    """A random MuJoCo configuration: base anywhere near the origin, any orientation, joints within limits."""
    q = np.zeros(model.nq)
    q[:3] = rng.uniform(-1.0, 1.0, 3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    lo, hi = model.jnt_range[1:, 0], model.jnt_range[1:, 1]
    q[7:] = rng.uniform(lo, hi)
    return q


def compare(n_configurations: int = 10, seed: int = 0) -> dict[str, float | int]:
    """Largest disagreement between the two models over random configurations."""
    mj_model = build_robot_spec().compile()
    mj_data = mujoco.MjData(mj_model)
    pin_model = build_pinocchio_model()
    pin_data = pin_model.createData()
    frame_ids = [pin_model.getFrameId(site) for site in g1.END_EFFECTOR_SITES]
    rng = np.random.default_rng(seed)
    errors = {"mass_matrix": 0.0, "gravity": 0.0, "ee_pos": 0.0}
    mass_mj = np.zeros((mj_model.nv, mj_model.nv))
    for _ in range(n_configurations):
        q_mj = random_configuration(mj_model, rng)
        mj_data.qpos[:] = q_mj
        mj_data.qvel[:] = 0.0
        mujoco.mj_forward(mj_model, mj_data)
        mujoco.mj_fullM(mj_model, mj_data, mass_mj)

        q_pin = mj_to_pin_q(q_mj)
        mass_pin = pin.crba(pin_model, pin_data, q_pin)
        mass_pin = np.triu(mass_pin) + np.triu(mass_pin, 1).T
        gravity_pin = pin.computeGeneralizedGravity(pin_model, pin_data, q_pin)
        pin.framesForwardKinematics(pin_model, pin_data, q_pin)

        T = base_velocity_transform(q_mj)
        errors["mass_matrix"] = max(errors["mass_matrix"], np.abs(T.T @ mass_pin @ T - mass_mj).max())
        errors["gravity"] = max(errors["gravity"], np.abs(T.T @ gravity_pin - mj_data.qfrc_bias).max())
        for site, fid in zip(g1.END_EFFECTOR_SITES, frame_ids, strict=True):
            err = np.abs(pin_data.oMf[fid].translation - mj_data.site(site).xpos).max()
            errors["ee_pos"] = max(errors["ee_pos"], err)
    return {
        "n_configurations": n_configurations,
        "seed": seed,
        "max_abs_mass_matrix_err": float(errors["mass_matrix"]),
        "max_abs_gravity_err": float(errors["gravity"]),
        "max_abs_ee_pos_err_m": float(errors["ee_pos"]),
        "total_mass_kg": float(sum(inertia.mass for inertia in pin_model.inertias)),
        "mujoco_total_mass_kg": float(mj_model.body_mass.sum()),
        "n_actuated": int(pin_model.nv - 6),
    }
