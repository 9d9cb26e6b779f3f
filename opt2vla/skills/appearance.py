"""Colours and procedural textures of the skill scenes (no image files: textures are generated with numpy)."""

from __future__ import annotations

import mujoco
import numpy as np

COLOURS: dict[str, tuple[float, float, float, float]] = {
    "white": (0.92, 0.92, 0.90, 1.0),
    "yellow": (0.95, 0.80, 0.15, 1.0),
    "blue": (0.15, 0.35, 0.80, 1.0),
    "tan": (0.82, 0.70, 0.50, 1.0),
    "gray": (0.50, 0.50, 0.52, 1.0),
}
TEXTURED: tuple[str, ...] = ("gray_metal", "wood")
TEXTURE_SIZE = 256


def _brushed_metal(rng: np.random.Generator) -> np.ndarray:
    """Fine horizontal streaks around mid gray."""
    rows = rng.normal(0.0, 0.06, (TEXTURE_SIZE, 1))
    grain = rng.normal(0.0, 0.03, (TEXTURE_SIZE, TEXTURE_SIZE))
    value = np.clip(0.58 + rows + grain, 0.0, 1.0)
    return np.repeat(value[..., None], 3, axis=2) * np.array([0.98, 1.0, 1.03])


def _wood(rng: np.random.Generator) -> np.ndarray:
    """Growth rings bent by low-frequency noise, in browns."""
    y, x = np.mgrid[0:TEXTURE_SIZE, 0:TEXTURE_SIZE] / TEXTURE_SIZE
    warp = 0.04 * np.sin(2 * np.pi * (3 * x + rng.uniform())) + 0.02 * np.sin(2 * np.pi * (7 * x + rng.uniform()))
    rings = 0.5 + 0.5 * np.sin(2 * np.pi * 14 * (y + warp))
    light, dark = np.array([0.72, 0.52, 0.32]), np.array([0.48, 0.31, 0.17])
    rgb = dark + (light - dark) * rings[..., None] ** 0.7
    return np.clip(rgb + rng.normal(0.0, 0.02, (TEXTURE_SIZE, TEXTURE_SIZE, 1)), 0.0, 1.0)


def material_name(appearance: str) -> str:
    return f"appearance_{appearance}"


def add_materials(spec: mujoco.MjSpec, appearances: set[str]) -> None:
    """Add one material per named appearance (a colour, or a generated texture for gray_metal and wood)."""
    rng = np.random.default_rng(0)  # fixed: a scene looks the same on every machine
    for name in sorted(appearances):
        material = spec.add_material(name=material_name(name))
        if name in COLOURS:
            material.rgba = COLOURS[name]
            continue
        pixels = {"gray_metal": _brushed_metal, "wood": _wood}[name](rng)
        texture = spec.add_texture(
            name=f"texture_{name}",
            type=mujoco.mjtTexture.mjTEXTURE_2D,
            width=TEXTURE_SIZE,
            height=TEXTURE_SIZE,
            nchannel=3,
        )
        texture.data = (pixels * 255).astype(np.uint8).tobytes()
        roles = list(material.textures)
        roles[int(mujoco.mjtTextureRole.mjTEXROLE_RGB)] = texture.name
        material.textures = roles
        material.texrepeat = [2.0, 2.0]
        material.texuniform = True
        material.specular = 0.6 if name == "gray_metal" else 0.2
