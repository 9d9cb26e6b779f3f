import numpy as np
import pytest
import torch

from opt2vla.control.force_tracking import EVALUATION_RANDOMIZATION, evaluate_force_tracking, summarize
from schemas.control import Variant
from tests.holding import holding_set_points


def test_force_tracking_scores_episodes_in_the_sustained_contact_window(library):
    """A policy that holds the reference's first pose against gravity (``tests/holding.py``; no reset noise, so no
    draw can swing an arm into the box) never reaches the box, so the measured force is zero and the MAE equals the
    target force (8 and 14 N are not evaluation targets; the test passes them)."""
    still = EVALUATION_RANDOMIZATION.model_copy(update={
        "reset_joint_pos_std_rad": 0.0, "reset_joint_vel_std_rad_s": 0.0, "reset_root_vel_std_m_s": 0.0})
    held: list[torch.Tensor] = []

    def hold_the_first_pose(env, obs):
        if not held:  # the first call sees the reset state: the reference's first pose
            offset = (holding_set_points(*env.sim.get_data(0)) - env.sim.default_joint_pos) / env.cfg.action_scale
            held.append(torch.from_numpy(offset).float())
        return held[0].expand(len(obs), -1)

    result = evaluate_force_tracking("box_pickup", Variant.FC, library, hold_the_first_pose,
                                     targets=(8.0, 14.0), randomization=still)
    episodes = sorted(result["records"], key=lambda e: e["target_force_n"])
    assert [e["target_force_n"] for e in episodes] == [8.0, 14.0] and result["scored_episodes"] == 2
    np.testing.assert_allclose([e["mae_n"] for e in episodes], [8.0, 14.0], atol=0.5)
    np.testing.assert_allclose([e["measured_mean_n"] for e in episodes], [0.0, 0.0], atol=0.5)
    assert abs(result["mae_n"] - 11.0) < 0.5 and result["fall_rate"] == 0.0 and result["success_rate"] == 0.0
    assert result["controller"] == "FC" and not any(e["success"] for e in episodes)


def test_the_summary_pools_samples_over_episodes():
    """Errors {1, 3} (2 samples) and {6} (1 sample): MAE 10/3, std of [1, 3, 6]; an unscored episode still counts
    for the fall rate."""
    episodes = [
        {"mae_n": 2.0, "mean_sq_error_n2": 5.0, "samples": 2, "fell": False, "success": True},
        {"mae_n": 6.0, "mean_sq_error_n2": 36.0, "samples": 1, "fell": False, "success": False},
        {"mae_n": None, "mean_sq_error_n2": None, "samples": 0, "fell": True, "success": False},
    ]
    summary = summarize(episodes)
    assert summary["mae_n"] == pytest.approx(10 / 3) and summary["std_n"] == pytest.approx(np.std([1, 3, 6]))
    assert summary["episodes"] == 3 and summary["scored_episodes"] == 2 and summary["fall_rate"] == pytest.approx(1 / 3)
    assert summary["success_rate"] == pytest.approx(1 / 3)
