import mujoco
import numpy as np

from opt2vla.robot import model as robot
from opt2vla.sim.benchmark import bench_render, bench_sim
from opt2vla.sim.render import CameraRenderer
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


def test_benchmarks_report_their_keys():
    sim = bench_sim(num_envs=4, n_control_steps=3, repeats=1)
    assert {"raw_physics_steps_per_s", "control_steps_per_s", "ratio"} <= sim.keys() and sim["ratio"] > 0
    render = bench_render(n_frames=2, repeats=1)
    assert {"bare_fps", "pipeline_fps", "ratio"} <= render.keys() and render["ratio"] > 0
