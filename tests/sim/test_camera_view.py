"""The chest camera shows what a skill is about: both palms and the object stay in the frame through teacher
episodes of every skill, and the projection agrees with what the renderer draws."""

import numpy as np
import pytest

from opt2vla.control.env import ForceTrackingEnv
from opt2vla.control.force_tracking import EVALUATION_RANDOMIZATION
from opt2vla.control.references import ReferenceLibrary
from opt2vla.control.rollout import run_first_episodes, teacher_actor
from opt2vla.sim.render import CameraRenderer, project_to_image
from opt2vla.skills import get_skill
from opt2vla.trajopt.library import Case, solve_group, tables
from schemas.control import ControlEnvConfig, Variant
from schemas.skills import BoxPickupParams, ShelfPushParams, WipeParams
from schemas.trajopt import TrajOptConfig
from tests.cases import short_s

PARAMS = {"wipe": WipeParams(), "shelf_push": ShelfPushParams(), "box_pickup": BoxPickupParams()}


@pytest.mark.parametrize("skill", list(PARAMS))
def test_both_palms_and_the_object_stay_in_view_through_an_episode(skill):
    knots, _ = tables(solve_group([Case(skill, PARAMS[skill], 10.0, duration_s=short_s(skill))], TrajOptConfig()))
    library = ReferenceLibrary(knots)
    env = ForceTrackingEnv(skill, library, Variant.FCT, 1, ControlEnvConfig(randomization=EVALUATION_RANDOMIZATION),
                           seed=0, n_workers=1, trajectories=np.array([0]))
    model, data = env.sim.get_data(0)
    palms = [model.site(f"{side}_palm").id for side in ("left", "right")]
    body = get_skill(skill).object_body
    in_view: list[bool] = []

    def look(step, sensing, ref, alive):
        if step % 10 == 0:
            env.sim.refresh_data(0, model, data)
            points = [*data.site_xpos[palms]] + ([] if body is None else [data.xpos[model.body(body).id]])
            in_view.append(bool(project_to_image(model, data, np.array(points))[1].all()))

    try:
        [outcome] = run_first_episodes(env, teacher_actor, look)
    finally:
        env.close()
    assert outcome.success and len(in_view) > 50
    assert np.mean(in_view) >= 0.95


def test_the_projection_lands_where_the_renderer_draws():
    """The pickup box's top centre, projected, falls on a yellow pixel (the nominal appearance's box colour) of the
    rendered chest view, and a point behind the camera is not visible."""
    import mujoco

    from opt2vla.skills import get_skill
    from opt2vla.skills.box_pickup import BOX_HALF_M

    model = get_skill("box_pickup").make_model(BoxPickupParams())
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    top = data.xpos[model.body("pickup_box").id] + [0.0, 0.0, BOX_HALF_M[2]]
    pixels, visible = project_to_image(model, data, np.array([top, [-2.0, 0.0, 1.0]]))
    with CameraRenderer(model) as camera:
        image = camera.render(data).astype(int)
    red, green, blue = image[int(pixels[0, 1]), int(pixels[0, 0])]
    assert visible.tolist() == [True, False]
    assert red > 150 and green > 150 and blue < 100, (red, green, blue)
