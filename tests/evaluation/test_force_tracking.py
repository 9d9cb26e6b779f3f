import numpy as np
import torch

from opt2vla.evaluation.force_tracking import evaluate_force_tracking
from schemas.control import Variant


def test_force_tracking_scores_episodes_in_the_sustained_contact_window(library):
    """With a zero policy the robot follows its PD set-points at the default pose: it never reaches the box, so
    the measured force is zero and the MAE equals the target force (8 and 14 N are not evaluation targets; the
    test passes them explicitly)."""
    result = evaluate_force_tracking("box_pickup", Variant.FC, library, lambda obs: torch.zeros(len(obs), 29),
                                     targets=(8.0, 14.0))
    assert result["episodes"] == 2 and result["episodes_with_contact_window"] == 2
    np.testing.assert_allclose(list(result["per_target"].values()), [8.0, 14.0], atol=0.5)
    assert abs(result["mae_n"] - 11.0) < 0.5 and result["fell_fraction"] == 0.0
