import mujoco
import numpy as np
import pytest

from opt2vla.robot import g1_constants as g1
from opt2vla.sim.batched import NO_RESET_NOISE, BatchedSim, ResetNoise, Sensing
from opt2vla.skills import get_skill
from schemas.skills import BoxPickupParams
from tests.holding import holding_set_points


@pytest.fixture(scope="module")
def pickup():
    return get_skill("box_pickup")


def _run(sim: BatchedSim, n_steps: int) -> np.ndarray:
    for _ in range(n_steps):
        sim.step(sim.default_joint_pos)
    return sim.sense().joint_pos


def test_seeded_rollouts_are_reproducible(pickup):
    sims = [BatchedSim(pickup, [pickup.default_params()] * 4, seed=s) for s in (5, 5, 6)]
    try:
        a, b, c = (_run(sim, 40) for sim in sims)
    finally:
        for sim in sims:
            sim.close()
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_reset_noise_has_the_papers_standard_deviations(pickup):
    sim = BatchedSim(pickup, [pickup.default_params()] * 64, seed=0)
    try:
        sim.reset(noise=ResetNoise())
        s = sim.sense()
        qvel = np.concatenate([sh.fields["qvel"] for sh in sim.shards])
    finally:
        sim.close()
    assert np.std(s.joint_pos - sim.default_joint_pos) == pytest.approx(0.03, rel=0.1)
    assert np.std(s.joint_vel) == pytest.approx(0.06, rel=0.1)
    assert np.std(qvel[:, 0:3]) == pytest.approx(0.05, rel=0.25)
    assert np.all(s.time_s == 0.0)


def test_each_simulation_keeps_its_own_scene_parameters(pickup):
    params = [BoxPickupParams(box_mass_kg=0.5, table_height_m=0.62), BoxPickupParams(box_mass_kg=2.0),
              BoxPickupParams(box_mass_kg=1.0, appearance=4)]
    sim = BatchedSim(pickup, params, n_workers=2)
    try:
        for env, p in enumerate(params):
            model, data = sim.get_data(env)
            assert model.body("pickup_box").mass[0] == pytest.approx(p.box_mass_kg)
            assert data.body("table").xpos[2] == pytest.approx(p.table_height_m)
            assert data.body("pickup_box").xpos[2] == pytest.approx(p.table_height_m + 0.07, abs=1e-6)
        views = [sim.get_data(env) for env in range(len(params))]
        _run(sim, 100)  # 0.5 s: the box stays on its own table
        qpos = sim.sense().base_pos
        for env, p in enumerate(params):
            model, data = views[env]
            assert sim.refresh_data(env, model, data) is data  # the kept data follows the simulation
            assert data.qpos[:3] == pytest.approx(qpos[env])
            assert data.body("pickup_box").xpos[2] == pytest.approx(p.table_height_m + 0.07, abs=2e-3)
    finally:
        sim.close()


def test_pd_torques_are_clipped_to_the_joint_limits(pickup):
    sim = BatchedSim(pickup, [pickup.default_params()], n_workers=1)
    try:
        sim.reset(noise=NO_RESET_NOISE)
        target = sim.default_joint_pos.copy()
        wrist = g1.JOINT_NAMES.index("right_wrist_pitch_joint")
        target[wrist] += 1.0  # kp * 1 rad is far above the 5 N m limit
        sim.step(target)
        torque = sim.sense().joint_torque[0]
    finally:
        sim.close()
    assert torque[wrist] == pytest.approx(5.0)
    assert np.all(np.abs(torque) <= sim.model.jnt_actfrcrange[1:30, 1] + 1e-9)


def test_standing_torques_follow_the_pd_law(pickup):
    sim = BatchedSim(pickup, [pickup.default_params()], n_workers=1)
    try:
        sim.reset(noise=NO_RESET_NOISE)
        _run(sim, 400)  # settle for 2 s
        s = sim.sense()
    finally:
        sim.close()
    kp, kd = (np.array([g[j] for j in g1.JOINT_NAMES]) for g in g1.pd_gains())
    expected = kp * (sim.default_joint_pos - s.joint_pos[0]) - kd * s.joint_vel[0]
    np.testing.assert_allclose(s.joint_torque[0], expected, atol=0.05)
    np.testing.assert_allclose(s.arm_torque[0], s.joint_torque[0][-14:])


def test_observation_groups_are_named_tensors(pickup):
    sim = BatchedSim(pickup, [pickup.default_params()] * 3, n_workers=2)
    try:
        obs = sim.observations({"policy": ["joint_pos", "palm_force"], "privileged": ["base_pos", "ee_pos"]})
        assert obs["policy"].shape == (3, 31) and obs["privileged"].shape == (3, 15)
        one = sim.observations({"policy": ["joint_pos"]}, ids=np.array([2]))
        np.testing.assert_allclose(one["policy"][0], obs["policy"][2, :29])
        with pytest.raises(KeyError, match="unknown sensing fields"):
            sim.observations({"policy": ["joint_angles"]})
    finally:
        sim.close()
    assert "palm_force" in Sensing.field_names()


def test_closed_loop_steps_every_shard(pickup):
    sim = BatchedSim(pickup, [pickup.default_params()] * 5, n_workers=2)
    seen = []
    try:
        sim.run_closed_loop(lambda ids: np.tile(sim.default_joint_pos, (len(ids), 1)), 3,
                            after_step=lambda ids: seen.append(tuple(ids)))
        np.testing.assert_allclose(sim.sense().time_s, 3 * 0.005)
    finally:
        sim.close()
    assert sorted(set(seen)) == [(0, 1), (2, 3, 4)] and len(seen) == 6


def test_palm_force_is_zero_without_contact(pickup):
    """The hands held clear of the table (the pose held against gravity, ``tests/holding.py``) read exactly zero."""
    sim = BatchedSim(pickup, [pickup.default_params()], n_workers=1)
    try:
        holding = holding_set_points(*sim.get_data(0))
        for _ in range(50):
            sim.step(holding)
        assert np.all(sim.sense().palm_force == 0.0)
        model, data = sim.get_data(0)
        assert isinstance(model, mujoco.MjModel) and data.time == pytest.approx(0.25)
    finally:
        sim.close()


def test_per_simulation_pd_gains_gravity_and_state(pickup):
    sim = BatchedSim(pickup, [pickup.default_params()] * 3, n_workers=2)
    try:
        kp, kd = (np.array([g[j] for j in g1.JOINT_NAMES]) for g in g1.pd_gains())
        sim.set_pd(np.array([1]), 0.5 * kp[None], 0.5 * kd[None])
        sim.set_gravity(np.array([2]), np.array([[0.0, 0.0, -9.81 * 1.1]]))
        qpos = sim.sense().joint_pos.copy()
        sim.reset(noise=NO_RESET_NOISE)
        m1, _ = sim.get_data(1)
        m0, _ = sim.get_data(0)
        np.testing.assert_allclose(m1.actuator_gainprm[:, 0], 0.5 * kp)
        np.testing.assert_allclose(m1.actuator_biasprm[:, 2], -0.5 * kd)
        np.testing.assert_allclose(m0.actuator_gainprm[:, 0], kp)
        _run(sim, 100)  # softer legs sag further under the same load
        error = np.abs(sim.sense().joint_pos - sim.default_joint_pos)[:, 3]  # left knee
        assert error[1] > 1.5 * error[0]
        m2, _ = sim.get_data(2)
        assert m2.opt.gravity[2] == pytest.approx(-9.81 * 1.1)
        state = sim.sense()
        qpos_robot = np.concatenate([state.base_pos, state.base_quat, qpos], axis=1)[:1]
        sim.set_robot_state(np.array([0]), qpos_robot, np.zeros((1, 35)))
        np.testing.assert_allclose(sim.sense(np.array([0])).joint_pos, qpos[:1])
    finally:
        sim.close()


def test_what_is_done_to_one_simulation_leaves_the_others_bit_identical(pickup):
    """No coupling between the simulations of one shard: re-gaining, re-weighting and resetting simulation 3 mid-run
    leaves simulation 0's trajectory exactly as in a run where nothing is done to 3."""
    def trajectory(disturb: bool) -> np.ndarray:
        sim = BatchedSim(pickup, [pickup.default_params()] * 4, n_workers=1, seed=0)
        try:
            kp, kd = (np.array([g[j] for j in g1.JOINT_NAMES]) for g in g1.pd_gains())
            out = []
            for step in range(40):
                if disturb and step == 10:
                    sim.set_pd(np.array([3]), 1.3 * kp[None], 2.0 * kd[None])
                    sim.set_gravity(np.array([3]), np.array([[0.0, 0.0, -8.0]]))
                    sim.reset(np.array([3]))
                sim.step(sim.default_joint_pos)
                out.append(sim.qpos(np.array([0]))[0])
            return np.array(out)
        finally:
            sim.close()

    np.testing.assert_array_equal(trajectory(False), trajectory(True))
