import mujoco
import numpy as np
import pytest

from opt2vla.robot import model as robot
from opt2vla.sim.batched import SUBSTEPS
from opt2vla.sim.benchmark import bench_render, bench_sim
from opt2vla.sim.render import CameraRenderer, fast_renderer
from opt2vla.skills import get_skill
from schemas.skills import WipeParams


def _chest_image(params: WipeParams) -> np.ndarray:
    sk = get_skill("wipe")
    model = sk.make_model(params)
    data = mujoco.MjData(model)
    data.qpos[:36] = robot.default_qpos()
    mujoco.mj_forward(model, data)
    with CameraRenderer(model) as camera:
        return camera.render(data).copy()


def test_chest_camera_sees_the_table_and_its_appearance():
    white, wood = _chest_image(WipeParams(appearance=0)), _chest_image(WipeParams(appearance=2))
    assert white.shape == (240, 320, 3) and white.dtype == np.uint8
    assert white.std() > 10  # not a blank frame
    # the table fills the middle of the chest view: bright when white, brown (red > blue) when wood
    patch = (slice(100, 160), slice(120, 200))
    assert white[patch].mean() > 180
    assert wood[patch][..., 0].mean() > wood[patch][..., 2].mean() + 30


def test_the_benchmarks_compare_like_with_like():
    """Each ratio is its two measured rates, and its baseline does the same work: the bare renderer draws the very
    image the pipeline's camera draws; the closed loop runs the same physics plus a policy, so it is not faster."""
    sim = bench_sim(num_envs=4, n_control_steps=3, repeats=1)
    assert sim["ratio"] == pytest.approx(sim["control_steps_per_s"] * SUBSTEPS / sim["raw_physics_steps_per_s"])
    assert 0 < sim["ratio"] < 1.5  # timing noise aside
    render = bench_render(n_frames=2, repeats=1)
    assert render["ratio"] == pytest.approx(render["pipeline_fps"] / render["bare_fps"])
    sk = get_skill("box_pickup")
    model = sk.make_model(sk.default_params())
    data = mujoco.MjData(model)
    data.qpos[:36] = robot.default_qpos()
    mujoco.mj_forward(model, data)
    with CameraRenderer(model) as camera:
        pipeline = camera.render(data).copy()
    bare = fast_renderer(model, *robot.CHEST_CAMERA_RESOLUTION)
    try:
        bare.update_scene(data, camera=robot.CHEST_CAMERA)
        np.testing.assert_array_equal(bare.render(), pipeline)
    finally:
        bare.close()
