"""Box pickup: a table and a box of 0.5, 1 or 2 kg that look the same; both palms squeeze and lift it."""

from __future__ import annotations

import mujoco
import numpy as np

from opt2vla.geometry import box_corners
from opt2vla.skills.scene import (
    SCENE_CONTYPE,
    TABLE_HEIGHT_JITTER_M,
    FieldAccess,
    HandContactFace,
    SceneGroup,
    Skill,
    add_static_box,
    box_offset_variation,
    register_skill,
)
from schemas.skills import NOMINAL_PICKUP_TABLE_HEIGHT_M, PICKUP_APPEARANCES, PICKUP_BOX_MASSES_KG, BoxPickupParams
from schemas.to_generation import PICKUP_MIN_FORCE_N, BoxPickupGrid

TABLE_X_M = 0.50
TABLE_TOP_HALF_M = (0.25, 0.40, 0.02)
TABLE_LEG_HALF_XY_M = 0.025
BOX_HALF_M = np.array([0.07, 0.12, 0.07])
BOX_NOMINAL_XY_M = np.array([0.36, 0.0])
BOX_NOMINAL_MASS_KG = 1.0
LIFT_CLEARANCE_M = 0.05
TABLE_GEOMS = ("table_top", *(f"table_leg_{i}" for i in range(4)))


def add_table(spec: mujoco.MjSpec, x_m: float, height_m: float, top_half: tuple[float, float, float]) -> None:
    """A static table: a colliding top whose upper face is at the body origin, and four visual legs."""
    table = spec.worldbody.add_body(name="table", pos=[x_m, 0.0, height_m])
    add_static_box(table, "table_top", top_half, (0.0, 0.0, -top_half[2]))
    for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        add_static_box(table, f"table_leg_{i}", (TABLE_LEG_HALF_XY_M,) * 3, (0.0, 0.0, 0.0), collide=False)
        table.geoms[-1].pos = [sx * (top_half[0] - 0.04), sy * (top_half[1] - 0.04), 0.0]


def set_table_height(skill: Skill, field: FieldAccess, x_m: float, height_m: float, top_half_z: float) -> None:
    """Move the tabletop to ``height_m`` and stretch the (visual) legs down to the floor."""
    skill.set_body_pos(field, "table", np.array([x_m, 0.0, height_m]))
    leg_half = (height_m - 2 * top_half_z) / 2
    for i in range(4):
        gid = skill.nominal_model.geom(f"table_leg_{i}").id
        field("geom_size")[gid, 2] = leg_half
        field("geom_pos")[gid, 2] = -2 * top_half_z - leg_half


@register_skill
class BoxPickup(Skill):
    name = "box_pickup"
    params_type = BoxPickupParams
    title = "Box pickup"
    appearances = PICKUP_APPEARANCES
    contact_faces = {0: HandContactFace((0.0, 1.0, 0.0)), 1: HandContactFace((0.0, -1.0, 0.0))}
    prompt_template = "Pick up the box {adverb}."
    object_body = "pickup_box"
    force_scored_last_s = 2.0  # the hold after the lift
    horizon_after_reference_s = 2.0

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        add_table(spec, TABLE_X_M, NOMINAL_PICKUP_TABLE_HEIGHT_M, TABLE_TOP_HALF_M)
        box = spec.worldbody.add_body(
            name="pickup_box", pos=[*BOX_NOMINAL_XY_M, NOMINAL_PICKUP_TABLE_HEIGHT_M + BOX_HALF_M[2]]
        )
        box.add_freejoint(name="pickup_box_joint")
        box.add_geom(
            name="pickup_box_geom", type=mujoco.mjtGeom.mjGEOM_BOX, size=BOX_HALF_M, mass=BOX_NOMINAL_MASS_KG,
            contype=SCENE_CONTYPE, conaffinity=SCENE_CONTYPE, friction=[1.0, 0.005, 0.0001],
        )

    def apply(self, params: BoxPickupParams, field: FieldAccess) -> None:
        table_colour, box_colour = PICKUP_APPEARANCES[params.appearance]
        self.set_material(field, TABLE_GEOMS, table_colour)
        self.set_material(field, ("pickup_box_geom",), box_colour)
        set_table_height(self, field, TABLE_X_M, params.table_height_m, TABLE_TOP_HALF_M[2])
        xy = BOX_NOMINAL_XY_M + [params.box_offset_x_m, params.box_offset_y_m]
        self.set_free_body_pose(field, "pickup_box", np.array([*xy, params.table_height_m + BOX_HALF_M[2]]))
        self.set_body_mass(field, "pickup_box", params.box_mass_kg)

    def success(self, scene: dict, ee_pos: np.ndarray, palm_force_n: np.ndarray,
                object_pose: np.ndarray | None) -> bool:
        return box_pickup_success(object_pose[:, :3], object_pose[:, 3:], scene["table_height_m"])

    def grid_groups(self, grid: BoxPickupGrid) -> list[SceneGroup]:
        """Each mass with only the forces its grip can carry (the paper's per-mass range)."""
        groups = []
        for mass in grid.masses_kg:
            forces = tuple(sorted(f for f in grid.forces_n if f >= PICKUP_MIN_FORCE_N.get(mass, 0.0)))
            if forces:
                groups += [SceneGroup(BoxPickupParams(box_mass_kg=mass, box_offset_x_m=dx, box_offset_y_m=dy), forces)
                           for dx, dy in grid.box_offsets_m]
        return groups

    def sample_variation(self, rng: np.random.Generator) -> dict[str, object]:
        return box_offset_variation(rng) | {
                "table_height_m": NOMINAL_PICKUP_TABLE_HEIGHT_M + rng.uniform(-1, 1) * TABLE_HEIGHT_JITTER_M,
                "box_mass_kg": float(rng.choice(PICKUP_BOX_MASSES_KG))}


def box_pickup_success(
    box_pos: np.ndarray, box_quat: np.ndarray, table_top_z_m: float, box_half_m: np.ndarray = BOX_HALF_M
) -> bool:
    """Success when, at any sample, the lowest point of the oriented box clears the tabletop by >= 5 cm
    (no tilt constraint, no dwell). ``box_pos`` (T, 3), ``box_quat`` (T, 4) in w, x, y, z."""
    lowest = box_corners(np.atleast_2d(box_pos), np.atleast_2d(box_quat), box_half_m)[..., 2].min(axis=-1)
    return bool(np.any(lowest - table_top_z_m >= LIFT_CLEARANCE_M))
