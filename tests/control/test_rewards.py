import numpy as np
import pytest

from opt2vla.control.rewards import REWARD_TABLE, RewardInputs, rewards
from schemas.control import Variant


def _inputs(**changes) -> RewardInputs:
    z = {"joint_pos": 29, "ref_joint_pos": 29, "base_pos": 3, "ref_base_pos": 3, "base_ori_error": 3,
         "base_lin_vel": 3, "ref_base_lin_vel": 3, "base_ang_vel": 3, "ref_base_ang_vel": 3, "ee_pos": 12,
         "ref_ee_pos": 12, "arm_torque": 14, "ref_arm_torque": 14, "contact_force": 2, "ref_contact_force": 2,
         "action": 29, "action_prev": 29, "action_prev2": 29, "joint_torque": 29, "joint_acc": 29}
    values = {k: np.zeros((1, n)) for k, n in z.items()}
    values["torque_limit"] = np.full(29, 10.0)
    for k, v in changes.items():
        values[k] = np.asarray(v, dtype=float).reshape(1, -1) if k != "torque_limit" else np.asarray(v)
    return RewardInputs(**values)


def test_perfect_tracking_earns_every_task_weight():
    total, terms = rewards(_inputs(), Variant.FCT)
    assert total[0] == pytest.approx(6 * 3.0 + 2 * 2.0)
    assert set(terms) == {t.name for t in REWARD_TABLE}


def test_terms_against_hand_computed_values():
    joint = np.zeros(29)
    joint[0] = 0.1  # ||dq||^2 = 0.01 -> exp(-0.05)
    force = [3.0, -1.0]  # L1 = 4 N -> exp(-0.2)
    torque = np.zeros(14)
    torque[2] = 5.0  # ||du||^2 = 25 -> exp(-0.25)
    action = np.zeros(29)
    action[3] = 0.2  # second difference 0.2 -> 0.04
    u = np.zeros(29)
    u[4] = 5.0  # (5/10)^2 = 0.25
    acc = np.zeros(29)
    acc[5] = 100.0  # 1e4
    _, terms = rewards(_inputs(joint_pos=joint, contact_force=force, arm_torque=torque, action=action,
                               joint_torque=u, joint_acc=acc, base_ori_error=[0.1, 0, 0]), Variant.FCT)
    assert terms["joint_pos"][0] == pytest.approx(3.0 * np.exp(-0.05))
    assert terms["contact_force"][0] == pytest.approx(2.0 * np.exp(-0.2))
    assert terms["joint_torque"][0] == pytest.approx(2.0 * np.exp(-0.25))
    assert terms["base_ori"][0] == pytest.approx(3.0 * np.exp(-0.5))
    assert terms["action_rate"][0] == pytest.approx(-3.0 * 0.04)
    assert terms["torques"][0] == pytest.approx(-0.3 * 0.25)
    assert terms["joint_acc"][0] == pytest.approx(-1e-5 * 1e4)


def test_variants_drop_the_terms_the_table_notes_name():
    _, mo = rewards(_inputs(), Variant.MO)
    _, fc = rewards(_inputs(), Variant.FC)
    assert "contact_force" not in mo and "joint_torque" not in mo
    assert "contact_force" in fc and "joint_torque" not in fc
