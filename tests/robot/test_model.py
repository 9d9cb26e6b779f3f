import mujoco
import numpy as np
import pytest

from opt2vla.robot import g1_constants as g1
from opt2vla.robot import model as robot
from opt2vla.robot.consistency import compare


@pytest.fixture(scope="module")
def mj_model() -> mujoco.MjModel:
    return robot.build_robot_spec().compile()


def test_model_layout(mj_model):
    assert mj_model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert mj_model.joint(0).name == g1.ROOT_JOINT
    assert mj_model.nu == 29 and mj_model.nv == 35
    assert tuple(mj_model.joint(i).name for i in range(1, 30)) == g1.JOINT_NAMES
    assert mj_model.opt.timestep == pytest.approx(0.001)
    assert np.all(mj_model.dof_armature[6:] == pytest.approx(0.01))  # as in the model
    cam = mj_model.camera(robot.CHEST_CAMERA)
    assert tuple(mj_model.cam_resolution[cam.id]) == robot.CHEST_CAMERA_RESOLUTION
    assert mj_model.body(mj_model.cam_bodyid[cam.id]).name == g1.TORSO_BODY


def test_pd_actuators_use_motor_derived_gains_and_model_torque_limits(mj_model):
    kp, kd = g1.pd_gains()
    for i, joint in enumerate(g1.JOINT_NAMES):
        assert mj_model.actuator_gainprm[i, 0] == pytest.approx(kp[joint])
        assert mj_model.actuator_biasprm[i, 1] == pytest.approx(-kp[joint])
        assert mj_model.actuator_biasprm[i, 2] == pytest.approx(-kd[joint])
    limits = dict(zip(g1.JOINT_NAMES, mj_model.jnt_actfrcrange[1:, 1], strict=True))
    assert limits["left_knee_joint"] == 139 and limits["right_wrist_pitch_joint"] == 5
    # a 7520-22 motor (knee) at 35 Hz: I w^2 = 0.0251 * (2 pi 35)^2
    assert kp["left_knee_joint"] == pytest.approx(0.025101925 * (2 * np.pi * 35) ** 2)


def test_palm_sites_face_outward_from_the_hand_colliders(mj_model):
    data = mujoco.MjData(mj_model)
    data.qpos[:] = robot.default_qpos()
    mujoco.mj_forward(mj_model, data)
    for side in g1.HANDS:
        site, geom = data.site(f"{side}_palm"), data.geom(robot.hand_geom_name(side))
        normal = site.xmat.reshape(3, 3)[:, 2]
        half = mj_model.geom(robot.hand_geom_name(side)).size
        assert (site.xpos - geom.xpos) @ normal == pytest.approx(half[1], abs=1e-9)
        # at the default pose the palms face each other
        assert normal[1] * (1 if side == "left" else -1) < -0.9


def test_hand_colliders_cover_the_rubber_hand_meshes():
    for side in g1.HANDS:
        lo, hi = robot.hand_extents(side)
        assert np.all(hi - lo > 0.05) and np.all(hi - lo < 0.2)


def test_mujoco_and_pinocchio_agree():
    result = compare(n_configurations=10, seed=0)
    assert result["max_abs_mass_matrix_err"] <= 1e-8
    assert result["max_abs_gravity_err"] <= 1e-8
    assert result["max_abs_ee_pos_err_m"] <= 1e-9
    assert result["n_actuated"] == 29
    assert result["total_mass_kg"] == pytest.approx(result["mujoco_total_mass_kg"])


def test_the_hands_do_not_collide_with_each_other():
    """Both hand colliders touch the scene, never each other (no plan expects hand-hand contact): the compiled model
    excludes the pair of hand bodies (MuJoCo's signature: body1 << 16 | body2)."""
    model = robot.build_robot_spec().compile()
    left, right = sorted(model.body(g1.HAND_BODIES[s]).id for s in g1.HANDS)
    assert (left << 16) | right in {int(sig) for sig in model.exclude_signature}
