import numpy as np
import pytest
import torch

from opt2vla.control.observations import LEAD_TIMES_S, OBSERVATION_TABLE, actor_columns, group_dims, group_terms
from opt2vla.geometry import quat_to_matrix
from schemas.control import Variant

FORCE_OR_TORQUE = {"arm_torque", "ref_contact_force", "ref_arm_torque", "contact_force"}


def test_dimensions_follow_the_paper_table_with_g1_sizes():
    assert group_dims(Variant.FCT) == {"policy": 646 + 36, "privileged": 162}  # + ref_ee_motion, ours
    # Digit's 20 joints / 8 arm joints become G1's 29 / 14: histories 10 x 29, gains 2 x 29, strengths 29
    dims = {t.name: t.dim for t in OBSERVATION_TABLE}
    assert dims["joint_pos_history"] == dims["action_history"] == 290
    assert dims["arm_torque"] == dims["ref_arm_torque"] == 14 and dims["pd_gains"] == 58


def test_the_motion_only_actor_provably_receives_no_force_or_torque():
    for group in group_terms(Variant.MO).values():
        assert not {t.name for t in group} & FORCE_OR_TORQUE
    assert group_dims(Variant.MO) == {"policy": 646 + 36 - 14 - 2, "privileged": 162 - 14 - 2}


@pytest.mark.parametrize("variant", [Variant.FC, Variant.FCT])
def test_force_variants_get_the_force_command_and_only_fct_gets_to_torques_and_only_in_the_critic(variant):
    policy = {t.name for t in group_terms(variant)["policy"]}
    privileged = {t.name for t in group_terms(variant)["privileged"]}
    assert {"ref_contact_force", "arm_torque"} <= policy
    assert "ref_arm_torque" not in policy  # never an actor input
    assert ("ref_arm_torque" in privileged) is (variant == Variant.FCT)


@pytest.mark.parametrize("variant", [Variant.MO, Variant.FCT])
def test_rsl_rl_gives_the_actor_its_group_and_the_critic_both(library, variant):
    """What rsl-rl builds from our runner config: an empty or wrong ``obs_groups`` would silently give the critic
    the actor's inputs only."""
    from rsl_rl.runners import OnPolicyRunner

    from opt2vla.control.env import ForceTrackingEnv
    from opt2vla.control.training import runner_config
    from schemas.control import PPOSettings

    env = ForceTrackingEnv("box_pickup", library, variant, num_envs=2, seed=0, n_workers=1)
    try:
        runner = OnPolicyRunner(env, runner_config(PPOSettings(num_envs=2, hidden_dims=(8,))), log_dir=None,
                                device="cpu")
        dims = group_dims(variant)
        first = {name: next(m for m in model.modules() if isinstance(m, torch.nn.Linear)).in_features
                 for name, model in (("actor", runner.alg.actor), ("critic", runner.alg.critic))}
        assert first == {"actor": dims["policy"], "critic": dims["policy"] + dims["privileged"]}
    finally:
        env.close()


def test_the_actor_reads_how_far_its_targets_move_ahead(library):
    """``ref_ee_motion``: the reference end effectors' displacement over each lead time, rotated into the base frame
    (the actor's ``ref_ee_pos`` frame), without the command noise (which is one offset per episode)."""
    from opt2vla.control.env import ForceTrackingEnv

    env = ForceTrackingEnv("box_pickup", library, Variant.MO, num_envs=1, seed=0, n_workers=1,
                           trajectories=np.array([0]))
    try:
        for _ in range(60):
            obs, *_ = env.step(torch.from_numpy(env.teacher_action()).float())
        s, t = env.sim.sense(), env._t
        seen = obs["policy"][0, actor_columns(Variant.MO)["ref_ee_motion"]].double().numpy().reshape(-1, 4, 3)
        rotation = quat_to_matrix(s.base_quat)[0]
        now = library.ee_pos(np.array([0]), t)[0]
        for lead, motion in zip(LEAD_TIMES_S, seen, strict=True):
            np.testing.assert_allclose(motion, (library.ee_pos(np.array([0]), t + lead)[0] - now) @ rotation,
                                       atol=1e-6)
        assert np.abs(seen[-1]).max() > 1e-3  # the palms are on their way to the box
    finally:
        env.close()
