"""The force-tracking environment: the paper's observation layout per variant, finite rewards, reproducible
seeded rollouts, rsl-rl's asymmetric actor-critic wiring."""

import numpy as np
import pytest
import torch

from opt2vla.control.env import ForceTrackingEnv
from opt2vla.control.observations import OBS_GROUPS, group_dims
from opt2vla.control.rewards import REWARD_TABLE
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
    assert torch.isfinite(rewards).all()
    terms = {k.removeprefix("/reward/"): v for k, v in extras["log"].items() if k.startswith("/reward/")}
    assert terms.keys() == {t.name for t in REWARD_TABLE}  # FCT: every row of the paper's table
    assert rewards[-1].mean().item() == pytest.approx(sum(terms.values()), rel=1e-5)  # the reward is their sum
    # on the reference start the base and the hands are where the reference puts them: those kernels are near 1
    for name in ("base_pos", "base_ori", "ee_pos"):
        assert terms[name] > 0.8 * next(t.weight for t in REWARD_TABLE if t.name == name), name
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


def test_the_to_command_with_torques_realizes_the_to_grip_and_the_kinematic_one_does_not(library):
    """The TO command as a PD set-point ``q_ref + u_ref / kp`` reproduces the TO's grip force in MuJoCo (8 and
    14 N) within 1 N; the TO joint positions alone miss each grip by more than 3 N (at 12 Hz arms: 4.9 of 8 N, 1.5
    of 14 N). This is why FCT's teacher feeds the TO torques forward."""
    from opt2vla.control.force_tracking import EVALUATION_RANDOMIZATION
    from opt2vla.sim.batched import CONTROL_DT_S
    from schemas.control import ControlEnvConfig

    grips = {}
    for with_torque in (True, False):
        env = ForceTrackingEnv("box_pickup", library, Variant.FCT, num_envs=2, seed=0, n_workers=2,
                               config=ControlEnvConfig(randomization=EVALUATION_RANDOMIZATION),
                               trajectories=np.arange(2))
        try:
            steps = int(library.duration_s(np.arange(2)).min() / CONTROL_DT_S)
            forces = []
            for _ in range(steps):
                env.step(torch.from_numpy(env.expert_action(with_torque)).float())
                forces.append(env.last_sensing.palm_force.copy())
            grips[with_torque] = np.mean(forces[-100:], axis=0).mean(axis=1)  # the last 0.5 s of holding
        finally:
            env.close()
    np.testing.assert_allclose(grips[True], library.target_force_n[:2], atol=1.0)
    assert (np.abs(grips[False] - library.target_force_n[:2]) > 3.0).all(), grips[False]


def test_a_reset_puts_the_box_back_and_moves_the_table_within_one_centimetre(library):
    """Objects return to their placement at every episode start (a lifted box must not carry over), and the paper's
    table-height randomization moves tabletop and box together within +-1 cm."""
    env = ForceTrackingEnv("box_pickup", library, Variant.FCT, num_envs=2, seed=0, n_workers=1)
    try:
        model = env.sim.model
        table, box = model.body("table").id, model.body("pickup_box").id
        box_adr = model.jnt_qposadr[model.body_jntadr[box]]
        nominal = library.scenes[0]["table_height_m"]
        heights = []
        for _ in range(5):
            env.sim.shards[0].fields["qpos"][0, box_adr: box_adr + 3] += 0.2  # as if the box had been carried off
            env._reset(np.array([0]))
            sim_model, data = env.sim.get_data(0)
            height = sim_model.body_pos[table, 2]
            heights.append(height)
            assert abs(height - nominal) <= 0.01 + 1e-9
            np.testing.assert_allclose(data.xpos[box, 2] - height, 0.07, atol=1e-6)  # resting on the top
        assert np.ptp(heights) > 0.002
    finally:
        env.close()


def test_the_last_sensing_of_an_ended_episode_is_not_overwritten_by_the_reset(library):
    """A hand error bound of 1 um ends every episode at its first step: what ``last_sensing`` holds for that step is
    the simulation before the reset, not the new episode's reset noise (the env must not alias it)."""
    from schemas.control import ControlEnvConfig

    env = ForceTrackingEnv("box_pickup", library, Variant.FCT, num_envs=2, seed=0, n_workers=1,
                           config=ControlEnvConfig(max_ee_error_m=1e-6))
    try:
        _, _, done, _ = env.step(torch.zeros(2, 29))
        ended_velocities = env.last_sensing.joint_vel.copy()
        restarted = env.sim.sense().joint_vel
        assert done.all() and not np.allclose(ended_velocities, restarted)
    finally:
        env.close()


def test_joint_position_noise_is_drawn_per_environment(library):
    """Two environments on the same trajectory without reset noise see the same joints; the noise pushed into the
    joint-position history differs between them (one draw per environment, not one shared draw)."""
    from opt2vla.control.force_tracking import EVALUATION_RANDOMIZATION
    from schemas.control import ControlEnvConfig

    randomization = EVALUATION_RANDOMIZATION.model_copy(update={
        "joint_pos_std_rad": 0.05, "reset_joint_pos_std_rad": 0.0, "reset_joint_vel_std_rad_s": 0.0,
        "reset_root_vel_std_m_s": 0.0})
    env = ForceTrackingEnv("box_pickup", library, Variant.FCT, num_envs=2, seed=0, n_workers=1,
                           config=ControlEnvConfig(randomization=randomization), trajectories=np.array([0, 0]))
    try:
        env.step(torch.zeros(2, 29))
        noise = env._joint_history.flat()[:, -29:] - env.last_sensing.joint_pos
        np.testing.assert_allclose(env.last_sensing.joint_pos[0], env.last_sensing.joint_pos[1], atol=1e-9)
        assert np.abs(noise).max() > 0.01 and not np.allclose(noise[0], noise[1])
    finally:
        env.close()



@pytest.mark.parametrize(("joints", "noisy"), [("all", ("leg", "waist", "arm")), ("arms_and_legs", ("leg", "arm")),
                                               ("arms", ("arm",))])
def test_reset_noise_perturbs_only_the_chosen_joints(library, joints, noisy):
    from opt2vla.control.force_tracking import EVALUATION_RANDOMIZATION
    from opt2vla.robot import g1_constants as g1
    from schemas.control import ControlEnvConfig

    randomization = EVALUATION_RANDOMIZATION.model_copy(update={"reset_noise_joints": joints})
    env = ForceTrackingEnv("box_pickup", library, Variant.FCT, num_envs=3, seed=0, n_workers=1,
                           config=ControlEnvConfig(randomization=randomization))
    try:
        start = library.sample(env._trajectory, np.zeros(3)).joint_pos
        moved = np.abs(env.sim.qpos()[:, 7:7 + len(g1.JOINT_NAMES)] - start).max(0) > 1e-6
    finally:
        env.close()
    groups = {"leg": g1.LEG_JOINT_NAMES, "waist": g1.WAIST_JOINT_NAMES, "arm": g1.ARM_JOINT_NAMES}
    for group, names in groups.items():
        assert moved[[g1.JOINT_NAMES.index(n) for n in names]].all() == (group in noisy), group
        assert moved[[g1.JOINT_NAMES.index(n) for n in names]].any() == (group in noisy), group
