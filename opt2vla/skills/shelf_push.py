"""Shelf-box pushing: a fixed open shelf with a designated right-side wall; the right hand pushes a movable box
against that wall and holds it there."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from opt2vla.geometry import box_corners
from opt2vla.skills.scene import (
    SCENE_CONTYPE,
    FieldAccess,
    HandContactFace,
    SceneGroup,
    Skill,
    add_static_box,
    box_offset_variation,
    register_skill,
)
from schemas.skills import SHELF_APPEARANCES, ShelfPushParams
from schemas.to_generation import ShelfPushGrid

SHELF_X_M = 0.45
WALL_CONTACT_GAP_M = 0.002
"""The box touches the wall within this gap (the force loop engages)."""
SHELF_HALF_DEPTH_M = 0.20
BOARD_TOP_Z_M = 0.68
INNER_HALF_WIDTH_M = 0.30
WALL_HALF_THICKNESS_M = 0.015
WALL_HALF_HEIGHT_M = 0.20
BOX_HALF_M = np.array([0.06, 0.06, 0.06])
BOX_NOMINAL_XY_M = np.array([0.36, -0.04])
BOX_FRICTION = 0.8
"""The box on the board and on the back of the hand (the box has contact priority: its friction governs both)."""
GAP_BAND_M = (-0.005, 0.00001)
SHELF_GEOMS = ("shelf_board", "shelf_right_wall", "shelf_left_wall", "shelf_back_wall", "shelf_top", "shelf_base")


@dataclass(frozen=True)
class Wall:
    """The designated right wall: its inner face is the plane y = inner_y_m, spanning x_range_m and z_range_m."""

    inner_y_m: float
    x_range_m: tuple[float, float]
    z_range_m: tuple[float, float]


RIGHT_WALL = Wall(
    inner_y_m=-INNER_HALF_WIDTH_M,
    x_range_m=(SHELF_X_M - SHELF_HALF_DEPTH_M, SHELF_X_M + SHELF_HALF_DEPTH_M),
    z_range_m=(BOARD_TOP_Z_M, BOARD_TOP_Z_M + 2 * WALL_HALF_HEIGHT_M),
)


@register_skill
class ShelfPush(Skill):
    name = "shelf_push"
    params_type = ShelfPushParams
    title = "Shelf pushing"
    appearances = SHELF_APPEARANCES
    contact_faces = {1: HandContactFace((0.0, 1.0, 0.0), face="back")}
    prompt_template = "Push the box into the shelf {adverb}."
    object_body = "shelf_box"

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        shelf = spec.worldbody.add_body(name="shelf", pos=[SHELF_X_M, 0.0, 0.0])
        d, w, t, h = SHELF_HALF_DEPTH_M, INNER_HALF_WIDTH_M, WALL_HALF_THICKNESS_M, WALL_HALF_HEIGHT_M
        add_static_box(shelf, "shelf_board", (d, w + 2 * t, t), (0.0, 0.0, BOARD_TOP_Z_M - t))
        add_static_box(shelf, "shelf_right_wall", (d, t, h), (0.0, -w - t, BOARD_TOP_Z_M + h))
        add_static_box(shelf, "shelf_left_wall", (d, t, h), (0.0, w + t, BOARD_TOP_Z_M + h))
        add_static_box(shelf, "shelf_back_wall", (t, w + 2 * t, h), (d - t, 0.0, BOARD_TOP_Z_M + h))
        add_static_box(shelf, "shelf_top", (d, w + 2 * t, t), (0.0, 0.0, BOARD_TOP_Z_M + 2 * h + t))
        base_half_z = (BOARD_TOP_Z_M - 2 * t) / 2
        add_static_box(shelf, "shelf_base", (d - 0.03, w, base_half_z), (0.03, 0.0, base_half_z))
        box = spec.worldbody.add_body(name="shelf_box", pos=[*BOX_NOMINAL_XY_M, BOARD_TOP_Z_M + BOX_HALF_M[2]])
        box.add_freejoint(name="shelf_box_joint")
        box.add_geom(
            name="shelf_box_geom", type=mujoco.mjtGeom.mjGEOM_BOX, size=BOX_HALF_M, mass=0.5,
            contype=SCENE_CONTYPE, conaffinity=SCENE_CONTYPE, friction=[BOX_FRICTION, 0.005, 0.0001],
            priority=1,  # its friction governs both its contacts: the board and the back of the hand
        )

    def apply(self, params: ShelfPushParams, field: FieldAccess) -> None:
        shelf_colour, box_colour = SHELF_APPEARANCES[params.appearance]
        self.set_material(field, SHELF_GEOMS, shelf_colour)
        self.set_material(field, ("shelf_box_geom",), box_colour)
        xy = BOX_NOMINAL_XY_M + [params.box_offset_x_m, params.box_offset_y_m]
        self.set_free_body_pose(field, "shelf_box", np.array([*xy, BOARD_TOP_Z_M + BOX_HALF_M[2]]))
        self.set_body_mass(field, "shelf_box", params.box_mass_kg)

    def success(self, scene: dict, ee_pos: np.ndarray, palm_force_n: np.ndarray,
                object_pose: np.ndarray | None) -> bool:
        return shelf_push_success(object_pose[:, :3], object_pose[:, 3:])

    def grid_groups(self, grid: ShelfPushGrid) -> list[SceneGroup]:
        return [SceneGroup(ShelfPushParams(box_offset_x_m=dx, box_offset_y_m=dy), tuple(sorted(grid.forces_n)))
                for dx, dy in grid.box_offsets_m]

    def sample_variation(self, rng: np.random.Generator) -> dict[str, object]:
        return box_offset_variation(rng)

    def force_loop_engaged(self, object_qpos: np.ndarray) -> np.ndarray:
        """Only once the box touches the right wall: before, the hand pushes it along (a position task)."""
        return wall_gap_m(object_qpos[:, 0:3], object_qpos[:, 3:7]) <= WALL_CONTACT_GAP_M


def wall_gap_m(box_pos: np.ndarray, box_quat: np.ndarray, wall: Wall = RIGHT_WALL,
               box_half_m: np.ndarray = BOX_HALF_M) -> np.ndarray:
    """Signed gap (T,) between the box and the wall's inner face: positive apart, negative penetrating."""
    corners = box_corners(np.atleast_2d(box_pos), np.atleast_2d(box_quat), box_half_m)
    return corners[..., 1].min(axis=-1) - wall.inner_y_m


def shelf_push_success(box_pos: np.ndarray, box_quat: np.ndarray, wall: Wall = RIGHT_WALL,
                       box_half_m: np.ndarray = BOX_HALF_M) -> bool:
    """Success when, at any sample, the box overlaps the wall in world X and Z and the signed wall gap lies in
    [-5, +0.01] mm (no dwell)."""
    corners = box_corners(np.atleast_2d(box_pos), np.atleast_2d(box_quat), box_half_m)
    lo, hi = corners.min(axis=-2), corners.max(axis=-2)
    overlap_x = (lo[:, 0] < wall.x_range_m[1]) & (hi[:, 0] > wall.x_range_m[0])
    overlap_z = (lo[:, 2] < wall.z_range_m[1]) & (hi[:, 2] > wall.z_range_m[0])
    gap = lo[:, 1] - wall.inner_y_m
    in_band = (gap >= GAP_BAND_M[0]) & (gap <= GAP_BAND_M[1])
    return bool(np.any(overlap_x & overlap_z & in_band))
