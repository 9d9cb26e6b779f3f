"""The paper's reward table (components and weights) as data; each term is a pure function over N environments.

Task rewards are Gaussian-like kernels ``exp(-k ||ref - measured||^2)`` (the contact force uses the L1 norm);
penalties are squared norms with negative weights. The table notes: ``force`` terms (joint torque, contact force) are
absent from MO; the ``to_torque`` term (joint torque against the TO reference) is absent from FC as well. The torque
tracking acts on the 14 arm joints, the paper's "upper body" torques.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from schemas.control import Variant, variant_includes


@dataclass(frozen=True)
class RewardInputs:
    """Measured and reference quantities of N environments at one control step."""

    joint_pos: np.ndarray  # (N, 29)
    ref_joint_pos: np.ndarray
    base_pos: np.ndarray  # (N, 3)
    ref_base_pos: np.ndarray
    base_ori_error: np.ndarray  # (N, 3) rotation vector of ref^-1 * measured
    base_lin_vel: np.ndarray  # (N, 3)
    ref_base_lin_vel: np.ndarray
    base_ang_vel: np.ndarray  # (N, 3)
    ref_base_ang_vel: np.ndarray
    ee_pos: np.ndarray  # (N, 12)
    ref_ee_pos: np.ndarray
    arm_torque: np.ndarray  # (N, 14)
    ref_arm_torque: np.ndarray
    contact_force: np.ndarray  # (N, 2)
    ref_contact_force: np.ndarray
    action: np.ndarray  # (N, 29) a_t
    action_prev: np.ndarray  # a_{t-1}
    action_prev2: np.ndarray  # a_{t-2}
    joint_torque: np.ndarray  # (N, 29)
    torque_limit: np.ndarray  # (29,)
    joint_acc: np.ndarray  # (N, 29)


def _sq(x: np.ndarray) -> np.ndarray:
    return np.sum(np.square(x), axis=-1)


def kernel(scale: float, measured: str, reference: str) -> Callable[[RewardInputs], np.ndarray]:
    return lambda r: np.exp(-scale * _sq(getattr(r, reference) - getattr(r, measured)))


@dataclass(frozen=True)
class RewardTerm:
    name: str
    weight: float
    fn: Callable[[RewardInputs], np.ndarray]
    force: bool = False
    to_torque: bool = False

    def used_by(self, variant: Variant) -> bool:
        return variant_includes(variant, self.force, self.to_torque)


REWARD_TABLE: tuple[RewardTerm, ...] = (
    RewardTerm("joint_pos", 3.0, kernel(5.0, "joint_pos", "ref_joint_pos")),
    RewardTerm("base_pos", 3.0, kernel(20.0, "base_pos", "ref_base_pos")),
    RewardTerm("base_ori", 3.0, lambda r: np.exp(-50.0 * _sq(r.base_ori_error))),
    RewardTerm("base_lin_vel", 3.0, kernel(2.0, "base_lin_vel", "ref_base_lin_vel")),
    RewardTerm("base_ang_vel", 3.0, kernel(0.5, "base_ang_vel", "ref_base_ang_vel")),
    RewardTerm("ee_pos", 3.0, kernel(20.0, "ee_pos", "ref_ee_pos")),
    RewardTerm("joint_torque", 2.0, kernel(0.01, "arm_torque", "ref_arm_torque"), force=True, to_torque=True),
    RewardTerm("contact_force", 2.0,
               lambda r: np.exp(-0.05 * np.sum(np.abs(r.ref_contact_force - r.contact_force), axis=-1)),
               force=True),
    RewardTerm("action_rate", -3.0, lambda r: _sq(r.action - 2.0 * r.action_prev + r.action_prev2)),
    RewardTerm("torques", -0.3, lambda r: _sq(r.joint_torque / r.torque_limit)),
    RewardTerm("joint_acc", -1e-5, lambda r: _sq(r.joint_acc)),
)


def rewards(inputs: RewardInputs, variant: Variant) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Total reward (N,) and each weighted term of the variant."""
    terms = {t.name: t.weight * t.fn(inputs) for t in REWARD_TABLE if t.used_by(variant)}
    return sum(terms.values()), terms
