import numpy as np
import pytest
import torch
from tensordict import TensorDict

from opt2vla.control.benchmark import bench_ppo
from opt2vla.control.training import DaggerData, selection_rank, success_at_force_rate, train_controller
from schemas.control import PPOSettings, Variant


def test_smoke_training_exports_a_policy_that_runs(library, tmp_path):
    settings = PPOSettings(num_envs=4, iterations=2, num_steps_per_env=8, hidden_dims=(32, 32),
                           num_mini_batches=1, num_learning_epochs=1)
    result = train_controller("box_pickup", Variant.MO, library, settings, tmp_path, seed=0)
    assert result.checkpoint.is_file() and result.policy_onnx.is_file() and result.curves_png.is_file()
    assert len(result.curves["reward_per_step"]) == 2 and np.isfinite(result.curves["reward_per_step"]).all()
    assert torch.load(result.checkpoint, weights_only=False)["iter"] == 2  # the PPO iterations run, counted
    policy = torch.jit.load(str(result.policy_jit))
    action = policy(torch.zeros(1, 666))  # MO actor: 646 + ref_ee_motion (36) - arm torque (14) - force command (2)
    assert action.shape == (1, 29)


def _teacher_gap(policy, library, variant) -> float:
    """Mean squared gap between the policy's action and the teacher's along a teacher-driven rollout."""
    from opt2vla.control.env import ForceTrackingEnv

    env = ForceTrackingEnv("box_pickup", library, variant, num_envs=2, seed=7, n_workers=2)
    try:
        obs, gaps = env.get_observations(), []
        for _ in range(200):
            expert = torch.from_numpy(env.teacher_action()).float()
            with torch.inference_mode():
                gaps.append(((policy(obs["policy"]) - expert) ** 2).mean().item())
            obs, *_ = env.step(expert)
        return float(np.mean(gaps))
    finally:
        env.close()


def test_the_dagger_warm_start_brings_the_actor_to_the_teacher(library, tmp_path):
    common = dict(num_envs=2, iterations=0, hidden_dims=(64, 64), imitation_batch_size=512, imitation_steps=160)
    untrained = train_controller("box_pickup", Variant.FCT, library, PPOSettings(**common), tmp_path / "a")
    warm = train_controller("box_pickup", Variant.FCT, library, PPOSettings(**common, imitation_rounds=2),
                            tmp_path / "b")
    assert untrained.imitation_mse is None and warm.curves["imitation_action_mse"][0] < 0.05
    assert len(warm.curves["imitation_action_mse"]) == 2 and warm.curves["reward_per_step"] == []
    assert len(warm.curves["imitation_force_error_n"]) == 2 and min(warm.curves["imitation_force_error_n"]) < 10
    assert len(warm.curves["imitation_success_rate"]) == 2
    before = _teacher_gap(torch.jit.load(str(untrained.policy_jit)), library, Variant.FCT)
    after = _teacher_gap(torch.jit.load(str(warm.policy_jit)), library, Variant.FCT)
    assert after < 0.7 * before  # 2 episodes of data: the student is far from the teacher, but closer


def _record(success: bool, target: float, measured: float | None) -> dict:
    return {"success": success, "target_force_n": target, "measured_mean_n": measured}


def test_a_round_is_kept_for_success_at_the_commanded_force_not_task_success_alone():
    """The bench shelf case: task success everywhere but pressing far too hard loses to fewer successes that hold
    the force within the protocol's 5 N."""
    hard = [_record(True, 10.0, 24.0)] * 9 + [_record(False, 10.0, 11.0)]
    at_force = [_record(True, 10.0, 12.0)] * 7 + [_record(False, 10.0, 10.0)] * 3
    assert success_at_force_rate(hard) == 0.0 and success_at_force_rate(at_force) == pytest.approx(0.7)
    assert selection_rank(success_at_force_rate(at_force), 4.9) < selection_rank(success_at_force_rate(hard), 14.3)
    # the tolerance's edge passes, an episode without a sustained window fails, ties go to the lower force error
    assert success_at_force_rate([_record(True, 10.0, 15.0), _record(True, 10.0, None)]) == 0.5
    assert selection_rank(0.5, 1.0) < selection_rank(0.5, 2.0)


def test_the_summary_reports_the_kept_round_not_only_the_last():
    from tasks.fct_training import training_summary

    # the bench shelf rounds of results/README.md (round 3 kept), then round 2 made the best, then a tie
    curves = {"imitation_success_at_force_rate": [0.36, 0.14, 0.515], "imitation_force_error_n": [3.43, 14.27, 4.92],
              "imitation_success_rate": [0.55, 0.96, 0.83], "imitation_action_mse": [1e-3, 2e-3, 3e-3]}
    summary = training_summary(curves | {"imitation_success_at_force_rate": [0.36, 0.6, 0.1]})
    assert summary["kept_imitation_round"] == 2 and summary["kept_imitation_success_rate"] == 0.96
    assert summary["final_imitation_success_rate"] == 0.83  # the last round, kept apart
    assert training_summary(curves)["kept_imitation_round"] == 3
    tie = curves | {"imitation_success_at_force_rate": [0.6, 0.6, 0.1], "imitation_force_error_n": [4.9, 4.9, 1.0]}
    assert training_summary(tie)["kept_imitation_round"] == 2
    assert "kept_imitation_round" not in training_summary({"reward_per_step": [0.1, 0.2]})  # PPO only


def test_ppo_benchmark_splits_an_iteration_into_collection_and_update(library):
    result = bench_ppo(library, "box_pickup", num_envs=4, iterations=1)
    assert result["ratio"] == pytest.approx(result["control_steps_per_s"] / result["raw_ceiling_control_steps_per_s"])
    assert result["collection_control_steps_per_s"] > result["control_steps_per_s"]
    assert result["update_s_per_iteration"] > 0
    assert result["ratio"] < result["ratio_bound_by_update"] < 1
    # the physics of the visited states is part of the collection, never faster than it
    assert 0 < result["collection_ratio"] < 1
    assert result["visited_states_physics_control_steps_per_s"] == pytest.approx(
        result["collection_control_steps_per_s"] / result["collection_ratio"])


def test_dagger_data_keeps_the_students_groups_in_order_and_refuses_more_than_it_allocated():
    data = DaggerData(5, ["policy"])
    for step in range(2):
        obs = TensorDict({"policy": torch.full((2, 3), float(step)), "critic": torch.ones(2, 7)}, batch_size=[2])
        data.add(obs, torch.full((2, 29), float(step)))
    assert list(data.observations.keys()) == ["policy"] and len(data.observations) == len(data.labels) == 4
    assert data.observations["policy"][:, 0].tolist() == [0.0, 0.0, 1.0, 1.0] == data.labels[:, 0].tolist()
    with pytest.raises(ValueError, match="4 \\+ 2 samples exceed the 5 allocated"):
        data.add(obs, torch.zeros(2, 29))
