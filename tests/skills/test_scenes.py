import mujoco
import numpy as np
import pytest

from opt2vla.robot import model as robot
from opt2vla.skills import get_skill
from opt2vla.skills.appearance import material_name
from opt2vla.skills.sampling import sample_params
from schemas.errors import ConfigError, validated
from schemas.skills import SKILLS, BoxPickupParams, ShelfPushParams, WipeParams
from tests.holding import holding_set_points

ROBOT_BODIES_PREFIXES = ("pelvis", "left_", "right_", "waist", "torso")


def _settled(skill: str, params=None, seconds: float = 1.0) -> tuple[mujoco.MjModel, mujoco.MjData]:
    sk = get_skill(skill)
    model = sk.make_model(params or sk.default_params())
    data = mujoco.MjData(model)
    q = robot.default_qpos()
    data.qpos[: q.size] = q
    data.ctrl[:] = holding_set_points(model, data)
    for _ in range(int(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
    return model, data


@pytest.mark.parametrize("skill", SKILLS)
def test_robot_starts_clear_of_the_scene(skill):
    """At the default pose, held against gravity (``tests/holding.py``), the robot touches nothing but the floor (no
    palm force before the task begins)."""
    model, data = _settled(skill)
    for c in data.contact[: data.ncon]:
        names = {model.body(model.geom_bodyid[g]).name for g in (c.geom1, c.geom2)}
        robot_side = [n for n in names if n.startswith(ROBOT_BODIES_PREFIXES)]
        if robot_side:
            assert names - set(robot_side) == {"world"}, f"robot touches {names}"
    assert data.qpos[2] > 0.7


def test_unknown_skill_is_named_with_the_allowed_ones():
    with pytest.raises(ConfigError, match="unknown skill 'sweep'.*wipe, shelf_push, box_pickup"):
        get_skill("sweep")


@pytest.mark.parametrize(
    ("model", "values", "field"),
    [
        (WipeParams, {"appearance": 5}, "appearance"),
        (WipeParams, {"table_height_m": 1.2}, "table_height_m"),
        (BoxPickupParams, {"box_mass_kg": 0.0}, "box_mass_kg"),
        (ShelfPushParams, {"box_mass_kg": -1.0}, "box_mass_kg"),
        (BoxPickupParams, {"table_height_m": 0.3}, "table_height_m"),
    ],
)
def test_bad_scene_values_name_the_field_the_value_and_the_allowed_range(model, values, field):
    with pytest.raises(ConfigError) as info:
        validated(model, values)
    message = str(info.value)
    assert field in message and repr(next(iter(values.values()))) in message and "allowed" in message


def test_pickup_parameters_reach_the_model():
    sk = get_skill("box_pickup")
    light = sk.make_model(BoxPickupParams(box_mass_kg=0.5, table_height_m=0.62, appearance=3))
    heavy = sk.make_model(BoxPickupParams(box_mass_kg=2.0, table_height_m=0.75, appearance=3))
    assert light.body("pickup_box").mass[0] == pytest.approx(0.5)
    assert heavy.body("pickup_box").mass[0] == pytest.approx(2.0)
    np.testing.assert_allclose(heavy.body("pickup_box").inertia, 4 * light.body("pickup_box").inertia)
    # visually identical across masses
    box = light.geom("pickup_box_geom").id
    assert light.geom_matid[box] == heavy.geom_matid[box]
    np.testing.assert_allclose(light.geom_size[box], heavy.geom_size[box])
    # the tabletop and the box start move with the table height
    for model, height in ((light, 0.62), (heavy, 0.75)):
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        top = data.geom("table_top")
        assert top.xpos[2] + model.geom("table_top").size[2] == pytest.approx(height)
        assert data.body("pickup_box").xpos[2] == pytest.approx(height + model.geom("pickup_box_geom").size[2])


def test_appearances_change_the_materials():
    sk = get_skill("wipe")
    ids = {sk.make_model(WipeParams(appearance=i)).geom_matid[sk.nominal_model.geom("table_top").id] for i in range(5)}
    assert len(ids) == 5
    model = sk.nominal_model
    wood = model.material(material_name("wood"))
    assert model.mat_texid[wood.id][mujoco.mjtTextureRole.mjTEXROLE_RGB] >= 0


def test_sampling_is_seeded_and_stays_near_nominal():
    a, b, c = (sample_params("box_pickup", s) for s in (7, 7, 8))
    assert a == b and a != c
    assert a.box_mass_kg in (0.5, 1.0, 2.0)
    for seed in range(20):
        wipe = sample_params("wipe", seed)
        assert abs(wipe.table_height_m - WipeParams().table_height_m) <= 0.01
