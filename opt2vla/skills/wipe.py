"""Surface wiping: a table whose height varies, five appearances; the right palm strokes back and forth on it."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from opt2vla.skills.box_pickup import TABLE_GEOMS, add_table, set_table_height
from opt2vla.skills.scene import (
    CONTACT_THRESHOLD_N,
    TABLE_HEIGHT_JITTER_M,
    FieldAccess,
    HandContactFace,
    SceneGroup,
    Skill,
    register_skill,
)
from schemas.skills import NOMINAL_WIPE_TABLE_FRICTION, NOMINAL_WIPE_TABLE_HEIGHT_M, WIPE_APPEARANCES, WipeParams
from schemas.to_generation import WipeGrid

TABLE_X_M = 0.55
TABLE_TOP_HALF_M = (0.30, 0.45, 0.02)
MIN_STROKE_M = 0.05
MAX_STROKE_ANGLE_DEG = 30.0
REVERSAL_HYSTERESIS_M = 0.01
TORSIONAL_FRICTION_M = 0.005
ROLLING_FRICTION = 0.0001
PAD_CONTACT_SOLREF = (0.2, 1.0)
"""The wiping contact is a compliant pad (a sponge or folded cloth under the palm), not the rigid palm-on-wood of
MuJoCo's default (0.02 s, 1): time constant 0.2 s, critically damped; the palm sinks ~0.14 mm per newton (2.7 mm at
20 N, ~7 N/mm). Measured with the teacher on drag-planned 15 s wipes at 5-20 N (``results/README.md``): with the
rigid default the palm hopped along the table at mu 0.3-0.6 (force 0-39 N at a 10 N reference, 0 of 8 strokes
passed); at 0.1 s, 7 of 8; at 0.2 s, 8 of 8 at both ends of the friction range."""


@register_skill
class Wipe(Skill):
    name = "wipe"
    params_type = WipeParams
    title = "Surface wiping"
    appearances = WIPE_APPEARANCES
    contact_faces = {1: HandContactFace((0.0, 0.0, 1.0))}
    prompt_template = "Wipe the table with {adjective} pressure."

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        add_table(spec, TABLE_X_M, NOMINAL_WIPE_TABLE_HEIGHT_M, TABLE_TOP_HALF_M)
        top = spec.geom("table_top")
        top.priority = 1  # its friction, not the hand pad's (MuJoCo takes the larger), governs the wiping contact
        top.friction = [NOMINAL_WIPE_TABLE_FRICTION, TORSIONAL_FRICTION_M, ROLLING_FRICTION]
        top.solref = PAD_CONTACT_SOLREF

    def apply(self, params: WipeParams, field: FieldAccess) -> None:
        self.set_material(field, TABLE_GEOMS, WIPE_APPEARANCES[params.appearance])
        set_table_height(self, field, TABLE_X_M, params.table_height_m, TABLE_TOP_HALF_M[2])
        field("geom_friction")[self.nominal_model.geom("table_top").id][0] = params.table_friction

    def success(self, scene: dict, ee_pos: np.ndarray, palm_force_n: np.ndarray,
                object_pose: np.ndarray | None) -> bool:
        hand = self.evaluated_hands[0]
        return wipe_success(ee_pos[:, hand, :2], palm_force_n[:, hand] > CONTACT_THRESHOLD_N)

    def grid_groups(self, grid: WipeGrid) -> list[SceneGroup]:
        forces = tuple(sorted(grid.forces_n))
        return [SceneGroup(WipeParams(table_height_m=height), forces, angle)
                for height in grid.table_heights_m for angle in grid.stroke_angles_deg]

    def sample_variation(self, rng: np.random.Generator) -> dict[str, object]:
        return {"table_height_m": NOMINAL_WIPE_TABLE_HEIGHT_M + rng.uniform(-1, 1) * TABLE_HEIGHT_JITTER_M}


@dataclass(frozen=True)
class Stroke:
    start_xy: np.ndarray
    end_xy: np.ndarray

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(self.end_xy - self.start_xy))

    def angle_to_axis_deg(self, axis_xy: np.ndarray) -> float:
        """Angle between the stroke and the forward-backward axis (either direction), degrees."""
        d = self.end_xy - self.start_xy
        cos = abs(float(d @ axis_xy)) / max(np.linalg.norm(d) * np.linalg.norm(axis_xy), 1e-12)
        return float(np.degrees(np.arccos(min(cos, 1.0))))


def wipe_strokes(
    palm_xy: np.ndarray, in_contact: np.ndarray, forward_axis_xy: np.ndarray,
    hysteresis_m: float = REVERSAL_HYSTERESIS_M,
) -> list[Stroke]:
    """Split a palm trace into strokes: contact loss ends a stroke; along the forward axis, a retreat of more than
    ``hysteresis_m`` from the furthest point reached marks a reversal, which ends the stroke at that point and starts
    the next one there."""
    axis = np.asarray(forward_axis_xy, dtype=float)
    axis = axis / np.linalg.norm(axis)
    strokes: list[Stroke] = []
    start = extreme = None
    direction = 0
    for p, touching in zip(np.asarray(palm_xy, dtype=float), np.asarray(in_contact, dtype=bool), strict=True):
        if not touching:
            if start is not None and direction != 0:
                strokes.append(Stroke(start, extreme))
            start, direction = None, 0
            continue
        if start is None:
            start, extreme, direction = p, p, 0
            continue
        s, s_ext = p @ axis, extreme @ axis
        if direction == 0:
            if abs(s - start @ axis) > hysteresis_m:
                direction, extreme = (1 if s > start @ axis else -1), p
        elif direction * (s - s_ext) > 0:
            extreme = p
        elif direction * (s_ext - s) > hysteresis_m:
            strokes.append(Stroke(start, extreme))
            start, extreme, direction = extreme, p, -direction
    if start is not None and direction != 0:
        strokes.append(Stroke(start, extreme))
    return strokes


def wipe_success(palm_xy: np.ndarray, in_contact: np.ndarray, forward_axis_xy: np.ndarray = (1.0, 0.0)) -> bool:
    """Success when one continuous tabletop-contact stroke is >= 5 cm long and within 30 degrees of the
    reset-heading forward-backward axis (either direction)."""
    return any(
        s.length_m >= MIN_STROKE_M and s.angle_to_axis_deg(np.asarray(forward_axis_xy)) <= MAX_STROKE_ANGLE_DEG
        for s in wipe_strokes(palm_xy, in_contact, np.asarray(forward_axis_xy, dtype=float))
    )
