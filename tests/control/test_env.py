"""The force-tracking environment: the paper's observation layout per variant, finite rewards, reproducible
seeded rollouts, rsl-rl's asymmetric actor-critic wiring."""

import pytest
import torch

from opt2vla.control.env import ForceTrackingEnv
from opt2vla.control.observations import OBS_GROUPS, group_dims
from schemas.control import Variant


def _rollout(library, variant, seed, steps=30):
    env = ForceTrackingEnv("box_pickup", library, variant, num_envs=4, seed=seed, n_workers=2)
    try:
        obs = env.get_observations()
        out = []
        for _ in range(steps):
            obs, reward, done, extras = env.step(torch.zeros(4, 29))
            out.append((obs["policy"].clone(), reward.clone(), done.clone()))
        return env, out, extras
    finally:
        env.close()


@pytest.mark.parametrize("variant", list(Variant))
def test_observation_groups_have_the_tables_dimensions(library, variant):
    env = ForceTrackingEnv("box_pickup", library, variant, num_envs=2, seed=0, n_workers=1)
    try:
        obs = env.get_observations()
        dims = group_dims(variant)
        assert obs["policy"].shape == (2, dims["policy"]) and obs["privileged"].shape == (2, dims["privileged"])
    finally:
        env.close()


def test_zero_actions_hold_the_reference_start_with_finite_rewards(library):
    _, out, extras = _rollout(library, Variant.FCT, seed=1)
    rewards = torch.stack([r for _, r, _ in out])
    assert torch.isfinite(rewards).all() and rewards.mean() > 0
    assert not torch.stack([d for _, _, d in out]).any()  # 0.15 s near the start: nobody falls or times out
    assert {"/reward/contact_force", "/reward/joint_torque", "/termination/fell"} <= extras["log"].keys()


def test_seeded_rollouts_are_reproducible(library):
    _, a, _ = _rollout(library, Variant.FC, seed=3, steps=10)
    _, b, _ = _rollout(library, Variant.FC, seed=3, steps=10)
    _, c, _ = _rollout(library, Variant.FC, seed=4, steps=10)
    assert all(torch.equal(x[0], y[0]) for x, y in zip(a, b, strict=True))
    assert not torch.equal(a[-1][0], c[-1][0])


def test_the_critic_really_receives_the_privileged_group(library):
    from rsl_rl.runners import OnPolicyRunner

    env = ForceTrackingEnv("box_pickup", library, Variant.FCT, num_envs=4, seed=0, n_workers=2)
    cfg = {
        "num_steps_per_env": 4, "save_interval": 1000, "obs_groups": OBS_GROUPS,
        "actor": {"class_name": "MLPModel", "hidden_dims": [32, 32], "activation": "elu",
                  "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": 0.5}},
        "critic": {"class_name": "MLPModel", "hidden_dims": [32, 32], "activation": "elu"},
        "algorithm": {"class_name": "PPO", "num_learning_epochs": 1, "num_mini_batches": 1, "learning_rate": 1e-3},
    }
    try:
        runner = OnPolicyRunner(env, cfg, log_dir=None, device="cpu")
        dims = group_dims(Variant.FCT)
        critic_in = next(m for m in runner.alg.critic.modules() if isinstance(m, torch.nn.Linear)).in_features
        actor_in = next(m for m in runner.alg.actor.modules() if isinstance(m, torch.nn.Linear)).in_features
        assert actor_in == dims["policy"] and critic_in == dims["policy"] + dims["privileged"]
        runner.learn(num_learning_iterations=2)
    finally:
        env.close()
