"""Chest-camera and overview rendering through ``mujoco.Renderer`` with fast visual settings.

On CPU-only machines OpenGL is Mesa's llvmpipe: the default shadow map (4096^2), reflections and multisampling cost
about 10x (2-3.5 fps vs ~37 fps at 320x240), so they are turned off.
"""

from __future__ import annotations

import mujoco
import numpy as np

from opt2vla.robot.model import CHEST_CAMERA, CHEST_CAMERA_RESOLUTION

_SLOW_FLAGS = (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION)


def use_fast_visuals(model: mujoco.MjModel) -> None:
    model.vis.quality.shadowsize = 0
    model.vis.quality.offsamples = 0


def fast_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """A ``mujoco.Renderer`` with shadows, reflections and multisampling off."""
    use_fast_visuals(model)
    renderer = mujoco.Renderer(model, height=height, width=width)
    for flag in _SLOW_FLAGS:
        renderer.scene.flags[flag] = False
    return renderer


class CameraRenderer:
    """Renders one camera of a model into a reused uint8 (H, W, 3) buffer."""

    def __init__(self, model: mujoco.MjModel, camera: str = CHEST_CAMERA,
                 resolution: tuple[int, int] = CHEST_CAMERA_RESOLUTION):
        width, height = resolution
        self.camera = model.camera(camera).id
        self.renderer = fast_renderer(model, width, height)
        self.frame = np.empty((height, width, 3), dtype=np.uint8)
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._camera.fixedcamid = self.camera
        self._option = mujoco.MjvOption()

    def render(self, data: mujoco.MjData, model: mujoco.MjModel | None = None) -> np.ndarray:
        """The current image (the returned buffer is overwritten by the next call). ``model``: a model of the same
        structure whose fields differ (one simulation of a batch: its colours, table height); textures are shared."""
        if model is None:
            self.renderer.update_scene(data, camera=self.camera)
        else:
            mujoco.mjv_updateScene(model, data, self._option, None, self._camera, mujoco.mjtCatBit.mjCAT_ALL,
                                   self.renderer.scene)
        return self.renderer.render(out=self.frame)

    def close(self) -> None:
        self.renderer.close()

    def __enter__(self) -> CameraRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def project_to_image(model: mujoco.MjModel, data: mujoco.MjData, points: np.ndarray,
                     camera: str = CHEST_CAMERA) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (k, 2) (u right, v down) of world ``points`` (k, 3) in a camera's image (pinhole with the
    camera's vertical field of view and resolution), and whether each lies in front of the camera and inside the
    frame."""
    cam = model.camera(camera)
    width, height = model.cam_resolution[cam.id]
    rotation, origin = data.cam_xmat[cam.id].reshape(3, 3), data.cam_xpos[cam.id]
    local = (np.atleast_2d(points) - origin) @ rotation  # camera frame: x right, y up, looking along -z
    depth = -local[:, 2]
    focal = (height / 2) / np.tan(np.deg2rad(model.cam_fovy[cam.id]) / 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        pixels = np.stack([width / 2 + focal * local[:, 0] / depth, height / 2 - focal * local[:, 1] / depth], 1)
    visible = (depth > 0) & (pixels[:, 0] >= 0) & (pixels[:, 0] < width) & (pixels[:, 1] >= 0) & (
        pixels[:, 1] < height)
    return pixels, visible
