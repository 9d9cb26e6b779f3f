"""Sampling the paper's domain randomization for N environments, from a seeded generator."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from opt2vla.sim.batched import CONTROL_DT_S
from schemas.control import Randomization


@dataclass(frozen=True)
class EpisodeRandomization:
    """Per-episode draws (one row per environment)."""

    motor_strength: np.ndarray  # (N, 29)
    kp_factor: np.ndarray  # (N, 29)
    kd_factor: np.ndarray  # (N, 29)
    gravity_factor: np.ndarray  # (N,)
    action_delay_steps: np.ndarray  # (N,) whole control periods
    table_height_offset_m: np.ndarray  # (N,)
    table_friction: np.ndarray  # (N,) the wiping hand's sliding friction on the tabletop
    ee_command_offset_m: np.ndarray  # (N, 12) on the end-effector targets, base frame
    force_command_offset_n: np.ndarray  # (N, 2) on the palm force references


def sample_episode(config: Randomization, rng: np.random.Generator, n: int, n_joints: int = 29) -> EpisodeRandomization:
    def uniform(bounds: tuple[float, float], shape) -> np.ndarray:
        return rng.uniform(bounds[0], bounds[1], shape)

    delay_s = uniform(config.action_delay_s, n)
    return EpisodeRandomization(
        motor_strength=uniform(config.motor_strength, (n, n_joints)),
        kp_factor=uniform(config.pd_gain_factor, (n, n_joints)),
        kd_factor=uniform(config.pd_gain_factor, (n, n_joints)),
        gravity_factor=uniform(config.gravity_factor, n),
        action_delay_steps=np.rint(delay_s / CONTROL_DT_S).astype(int),
        table_height_offset_m=uniform(config.table_height_offset_m, n),
        table_friction=uniform(config.table_friction, n),
        ee_command_offset_m=rng.normal(0.0, config.ref_ee_pos_std_m, (n, 12)),
        force_command_offset_n=rng.normal(0.0, config.ref_contact_force_std_n, (n, 2)),
    )


def observation_noise(config: Randomization, rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    """Additive Gaussian noise for one step of observations, by observation name."""
    return {
        "joint_pos": rng.normal(0.0, config.joint_pos_std_rad, (n, 29)),
        "joint_vel": rng.normal(0.0, config.joint_vel_std_rad_s, (n, 29)),
        "base_lin_vel": rng.normal(0.0, config.base_lin_vel_std_m_s, (n, 3)),
        "base_ang_vel": rng.normal(0.0, config.base_ang_vel_std_rad_s, (n, 3)),
        "projected_gravity": rng.normal(0.0, config.gravity_proj_std, (n, 3)),
    }
