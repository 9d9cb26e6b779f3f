"""A new skill touches one module: a toy skill (a ball the right palm must press down) registered through the
same interface as the three factory skills, whose scene builds and simulates, whose variation samples and whose
success test the shared entry points (``trace_success``, ``evaluated_hands``, ``sample_params``, the teacher's
``contact_phases``) dispatch to, and whose prompt names the force band."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from pydantic import BaseModel, Field

from opt2vla.control.teacher import contact_phases
from opt2vla.robot import model as robot
from opt2vla.skills import get_skill, scene, skill_names
from opt2vla.skills.sampling import sample_params
from opt2vla.skills.scene import SCENE_CONTYPE, FieldAccess, HandContactFace, SceneGroup, Skill, register_skill
from opt2vla.skills.success import evaluated_hands, trace_success
from schemas.skills import SKILLS


class BallParams(BaseModel):
    appearance: int = Field(0, ge=0, le=4)
    ball_x_m: float = Field(0.45, ge=0.3, le=0.6)


class BallGrid(BaseModel):
    forces_n: tuple[float, ...]
    ball_xs_m: tuple[float, ...]


@pytest.fixture
def ball_press(monkeypatch) -> type[Skill]:
    """The toy skill, registered for this test only."""
    monkeypatch.setattr(scene, "_REGISTERED", scene.registered_skills())

    @register_skill
    class BallPress(Skill):
        name = "ball_press"
        title = "Ball pressing"
        params_type = BallParams
        appearances = ("white", "yellow", "blue", "tan", "wood")
        contact_faces = {1: HandContactFace((0.0, 0.0, 1.0))}
        prompt_template = "Press the ball {adverb}."
        object_body = "ball"

        def add_objects(self, spec: mujoco.MjSpec) -> None:
            ball = spec.worldbody.add_body(name="ball", pos=[0.45, -0.2, 0.08])
            ball.add_freejoint(name="ball_joint")
            ball.add_geom(name="ball_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.08, 0, 0], mass=0.3,
                          contype=SCENE_CONTYPE, conaffinity=SCENE_CONTYPE)

        def apply(self, params: BallParams, field: FieldAccess) -> None:
            self.set_material(field, ("ball_geom",), self.appearances[params.appearance])
            self.set_free_body_pose(field, "ball", np.array([params.ball_x_m, -0.2, 0.08]))

        def success(self, scene: dict, ee_pos, palm_force_n, object_pose) -> bool:
            pressed = palm_force_n[:, 1] > 1.0
            return bool(np.any(pressed & (object_pose[:, 2] < 0.085)))

        def grid_groups(self, grid: BallGrid) -> list[SceneGroup]:
            return [SceneGroup(BallParams(ball_x_m=x), tuple(sorted(grid.forces_n))) for x in grid.ball_xs_m]

        def sample_variation(self, rng: np.random.Generator) -> dict[str, object]:
            return {"ball_x_m": float(rng.uniform(0.4, 0.5))}

    get_skill.cache_clear()
    yield BallPress
    get_skill.cache_clear()


def test_a_registered_skill_builds_simulates_samples_and_is_scored_by_the_shared_entry_points(ball_press):
    assert skill_names() == [*SKILLS, "ball_press"]
    assert evaluated_hands("ball_press") == [1]
    assert get_skill("ball_press").prompt(3.0) == "Press the ball gently."
    assert get_skill("ball_press").prompt(20.0) == "Press the ball strongly."
    in_contact = np.ones((2, 2), dtype=bool)
    regulated, before_engagement = contact_phases("ball_press", in_contact, np.zeros((2, 7)))
    assert regulated.tolist() == [[False, True]] * 2 and not before_engagement.any()
    groups = get_skill("ball_press").grid_groups(BallGrid(forces_n=(10.0, 5.0), ball_xs_m=(0.4, 0.5)))
    assert [(g.scene.ball_x_m, g.forces_n) for g in groups] == [(0.4, (5.0, 10.0)), (0.5, (5.0, 10.0))]
    params = sample_params("ball_press", seed=3, appearance=2)
    assert isinstance(params, BallParams) and 0.4 <= params.ball_x_m <= 0.5 and params.appearance == 2

    sk = get_skill("ball_press")
    model = sk.make_model(params)
    data = mujoco.MjData(model)
    q = robot.default_qpos()
    data.qpos[: q.size] = q
    data.ctrl[:] = q[7:]
    for _ in range(200):
        mujoco.mj_step(model, data)
    ball = data.body("ball")
    assert ball.xpos[0] == pytest.approx(params.ball_x_m, abs=1e-3)  # its parameter placed it, it rests there
    pose = np.tile(np.concatenate([ball.xpos, ball.xquat]), (3, 1))

    ee = np.zeros((3, 4, 3))
    assert trace_success("ball_press", params.model_dump(), ee, np.array([[0, 0], [0, 2.0], [0, 0]]), pose)
    assert not trace_success("ball_press", params.model_dump(), ee, np.zeros((3, 2)), pose)
    assert not trace_success("ball_press", params.model_dump(), ee[:0], np.zeros((0, 2)), pose[:0])


def test_the_toy_skill_is_gone_after_its_test():
    assert skill_names() == list(SKILLS)
