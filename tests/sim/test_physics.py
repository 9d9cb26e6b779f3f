"""Physics sanity: the G1 stands under PD, and the palm force sensing (normal force, world force vector) and the
wrist F/T sensors read known loads."""

import mujoco
import numpy as np
import pytest

from opt2vla.robot import g1_constants as g1
from opt2vla.robot import model as robot
from opt2vla.sim.batched import BatchedSim, ResetNoise, face_contact_force
from opt2vla.skills import get_skill
from tests.holding import holding_set_points

GRAVITY = 9.81


def test_robot_stands_under_pd_for_ten_seconds():
    sk = get_skill("wipe")
    sim = BatchedSim(sk, [sk.default_params()] * 4, seed=3)
    sim.reset(noise=ResetNoise())
    try:
        for step in range(2000):  # 10 s at 200 Hz
            sim.step(sim.default_joint_pos)
            if step % 100 == 0:
                s = sim.sense()
                assert np.all(s.base_pos[:, 2] > 0.72), f"fell at {s.time_s}"
                assert np.all(s.projected_gravity[:, 2] < -0.97)  # tilt below ~14 degrees
        assert np.allclose(sim.sense().time_s, 10.0)
    finally:
        sim.close()


def _fixed_base_robot(side: str, palm_normal_world: np.ndarray, palm_point: np.ndarray) -> mujoco.MjSpec:
    """The robot welded in space, rotated so that ``side``'s palm at the default pose faces ``palm_normal_world``
    with its centre at ``palm_point``; gravity compensation on every robot body, so only the test load acts."""
    spec = robot.build_robot_spec()
    spec.delete(spec.joint(g1.ROOT_JOINT))
    spec.delete(spec.key(robot.HOME_KEYFRAME))
    model = spec.compile()
    data = mujoco.MjData(model)
    data.qpos[:] = robot.default_qpos()[7:]
    mujoco.mj_forward(model, data)
    site = data.site(f"{side}_palm")
    base_rot = data.body("pelvis").xmat.reshape(3, 3)
    normal_in_base = base_rot.T @ site.xmat.reshape(3, 3)[:, 2]
    point_in_base = base_rot.T @ (site.xpos - data.body("pelvis").xpos)
    quat = np.zeros(4)
    mujoco.mju_quatZ2Vec(quat, palm_normal_world)  # rotation taking z to the target normal
    to_target = np.zeros(4)
    from_normal = np.zeros(4)
    mujoco.mju_quatZ2Vec(from_normal, normal_in_base)
    mujoco.mju_negQuat(from_normal, from_normal)
    mujoco.mju_mulQuat(to_target, quat, from_normal)  # rotation taking the palm normal to the target
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, to_target)
    pelvis = spec.body("pelvis")
    pelvis.quat = to_target
    pelvis.pos = palm_point - rot.reshape(3, 3) @ point_in_base
    for body in spec.bodies[1:]:
        body.gravcomp = 1.0
    return spec


def _settle(spec: mujoco.MjSpec, seconds: float, each_step=None, palm_load_n: dict[str, float] | None = None
            ) -> tuple[mujoco.MjModel, mujoco.MjData, float]:
    """Run and return the palm readings of the last 0.5 s, per step and side: normal force, world force vector on
    the hand, wrist force (sensor frame). The set-points hold the default pose
    with ``palm_load_n`` pressing down on the palms (``tests/holding.py``): the compliant arm would otherwise tilt
    the palm under a heavy load, and the box would rest partly on friction."""
    model = spec.compile()
    data = mujoco.MjData(model)
    data.qpos[:29] = robot.default_qpos()[7:]
    data.ctrl[:] = holding_set_points(model, data, palm_load_n)
    sensors = {side: model.sensor(robot.palm_force_sensor_name(side)) for side in g1.HANDS}
    wrists = {side: model.sensor(robot.wrist_sensor_names(side)[0]) for side in g1.HANDS}
    n_steps = int(seconds / model.opt.timestep)
    readings = []
    for k in range(n_steps):
        if each_step is not None:
            each_step(model, data)
        mujoco.mj_step(model, data)
        if k >= n_steps - 500:
            slots = {s: robot.palm_contact_slots(data.sensordata[sen.adr[0]: sen.adr[0] + sen.dim[0]])
                     for s, sen in sensors.items()}
            palm = {s: face_contact_force(slots[s], -data.site(f"{s}_palm").xmat.reshape(3, 3)[:, 2]) for s in sensors}
            readings.append({s: palm[s][0] for s in sensors} | {f"{s}_vec": palm[s][1] for s in sensors}
                            | {f"{s}_collider": slots[s][:, 0].sum() for s in sensors}
                            | {f"{s}_wrist": data.sensordata[w.adr[0]: w.adr[0] + 3].copy() for s, w in wrists.items()})
    return model, data, readings


@pytest.mark.parametrize("mass_kg", [0.5, 1.5])
def test_box_resting_on_an_upturned_palm_reads_its_weight(mass_kg):
    palm_point = np.array([0.0, 0.0, 1.0])
    spec = _fixed_base_robot("left", np.array([0.0, 0.0, 1.0]), palm_point)
    half = 0.03
    box = spec.worldbody.add_body(name="load", pos=palm_point + [0, 0, half + 0.002])
    box.add_freejoint()
    box.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[half] * 3, mass=mass_kg,
                 contype=robot.SCENE_COLLISION_BITS, conaffinity=robot.SCENE_COLLISION_BITS)
    model, _, readings = _settle(spec, seconds=2.0, palm_load_n={"left": mass_kg * GRAVITY})
    hand_kg = model.body_subtreemass[model.body(g1.HAND_BODIES["left"]).id]
    left = np.mean([r["left"] for r in readings])
    assert left == pytest.approx(mass_kg * GRAVITY, rel=0.02)
    assert np.mean([r["right"] for r in readings]) == 0.0
    # the box pushes the palm straight down; the wrist sensor, like an uncompensated F/T sensor, carries box and hand
    weight = mass_kg * GRAVITY
    assert np.mean([r["left_vec"] for r in readings], 0) == pytest.approx([0.0, 0.0, -weight], abs=0.05 * weight)
    wrist = np.linalg.norm(np.mean([r["left_wrist"] for r in readings], 0))
    assert wrist == pytest.approx(weight + hand_kg * GRAVITY, rel=0.03)


def test_a_box_on_the_back_of_the_hand_is_not_palm_force():
    """The palm force is the palm face's contact force, not the collider's: a 1 kg box resting on the back of a
    palm-down hand loads the collider with its weight and the palm face with nothing."""
    palm_point = np.array([0.0, 0.0, 1.0])
    spec = _fixed_base_robot("left", np.array([0.0, 0.0, -1.0]), palm_point)
    data = mujoco.MjData(spec.compile())
    data.qpos[:] = robot.default_qpos()[7:]
    mujoco.mj_forward(spec.compile(), data)
    half = 0.03
    box = spec.worldbody.add_body(name="load", pos=data.site("left_hand_back").xpos + [0, 0, half + 0.002])
    box.add_freejoint()
    box.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[half] * 3, mass=1.0,
                 contype=robot.SCENE_COLLISION_BITS, conaffinity=robot.SCENE_COLLISION_BITS)
    _, _, readings = _settle(spec, seconds=2.0, palm_load_n={"left": GRAVITY})
    assert np.mean([r["left_collider"] for r in readings]) == pytest.approx(GRAVITY, rel=0.05)
    assert np.mean([r["left"] for r in readings]) == 0.0
    assert np.abs(np.mean([r["left_vec"] for r in readings], 0)).max() == 0.0


@pytest.mark.parametrize("force_n", [5.0, 15.0])
def test_palm_pressed_onto_a_table_by_a_known_force_reads_it(force_n):
    """The right arm is made passive (no PD, no joint friction) so the pushing force is the only load."""
    palm_point = np.array([0.0, 0.0, 1.0])
    spec = _fixed_base_robot("right", np.array([0.0, 0.0, -1.0]), palm_point)
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.2, 0.2, 0.02], pos=palm_point - [0, 0, 0.021],
                            contype=robot.SCENE_COLLISION_BITS, conaffinity=robot.SCENE_COLLISION_BITS)
    right_arm = [j for j in g1.ARM_JOINT_NAMES if j.startswith("right")]
    for actuator in spec.actuators:
        if actuator.target in right_arm:
            actuator.gainprm[0] = 0.0
            actuator.biasprm[:3] = [0.0, 0.0, 0.0]
    for joint in right_arm:
        spec.joint(joint).frictionloss = 0.0
        spec.joint(joint).damping = [0.5, 0.0, 0.0]
    hand = g1.HAND_BODIES["right"]

    def push(model: mujoco.MjModel, data: mujoco.MjData) -> None:
        data.qfrc_applied[:] = 0.0
        site = data.site("right_palm")
        mujoco.mj_applyFT(model, data, force_n * site.xmat.reshape(3, 3)[:, 2], np.zeros(3), site.xpos,
                          model.body(hand).id, data.qfrc_applied)

    _, _, readings = _settle(spec, seconds=2.0, each_step=push)
    assert np.mean([r["right"] for r in readings]) == pytest.approx(force_n, rel=0.02)
    assert np.mean([r["right_vec"] for r in readings], 0) == pytest.approx([0.0, 0.0, force_n], abs=0.03 * force_n)
