import numpy as np
import torch

from opt2vla.control.training import train_controller
from schemas.control import PPOSettings, Variant


def test_smoke_training_exports_a_policy_that_runs(library, tmp_path):
    settings = PPOSettings(num_envs=4, iterations=2, num_steps_per_env=8, hidden_dims=(32, 32),
                           num_mini_batches=1, num_learning_epochs=1)
    result = train_controller("box_pickup", Variant.MO, library, settings, tmp_path, seed=0)
    assert result.checkpoint.is_file() and result.policy_onnx.is_file() and result.curves_png.is_file()
    assert len(result.curves["reward_per_step"]) == 2 and np.isfinite(result.curves["reward_per_step"]).all()
    policy = torch.jit.load(str(result.policy_jit))
    action = policy(torch.zeros(1, 630))  # MO actor: 646 minus the arm torque (14) and force command (2)
    assert action.shape == (1, 29)
