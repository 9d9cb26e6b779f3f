"""Scene parameters of the three skills, and their appearance tables (the paper's evaluation appearance table)."""

from __future__ import annotations

from typing import Annotated, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field

SkillName = Literal["wipe", "shelf_push", "box_pickup"]
"""A skill's name as flow parameters take it: the Prefect UI shows a choice, and validates a run before it starts."""
SKILLS: tuple[str, ...] = get_args(SkillName)
N_APPEARANCES = 5

WIPE_APPEARANCES: tuple[str, ...] = ("white", "gray_metal", "wood", "blue", "yellow")
"""Table appearance of the wipe scene; gray_metal and wood are procedurally generated textures."""
SHELF_APPEARANCES: tuple[tuple[str, str], ...] = (
    ("white", "yellow"),
    ("yellow", "blue"),
    ("tan", "blue"),
    ("blue", "tan"),
    ("gray", "yellow"),
)
"""(shelf, box) colours of the shelf_push scene."""
PICKUP_APPEARANCES: tuple[tuple[str, str], ...] = (
    ("white", "yellow"),
    ("yellow", "white"),
    ("blue", "white"),
    ("tan", "blue"),
    ("tan", "yellow"),
)
"""(table, box) colours of the box_pickup scene."""
PICKUP_BOX_MASSES_KG: tuple[float, ...] = (0.5, 1.0, 2.0)

NOMINAL_WIPE_TABLE_HEIGHT_M = 0.67
NOMINAL_PICKUP_TABLE_HEIGHT_M = 0.66
TABLE_HEIGHT_RANGE_M = (0.60, 0.85)
"""Table heights the G1 can work at from its standing pose (hands reach down to about 0.6 m, up to 0.85 m)."""

Appearance = Annotated[int, Field(ge=0, le=N_APPEARANCES - 1, description="index into the skill's appearance table")]
TableHeight = Annotated[
    float,
    Field(ge=TABLE_HEIGHT_RANGE_M[0], le=TABLE_HEIGHT_RANGE_M[1], description="tabletop height above the floor (m)"),
]
Offset = Annotated[float, Field(ge=-0.06, le=0.06, description="offset from the nominal placement (m)")]


class _SceneParams(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    appearance: Appearance = 0


WIPE_TABLE_FRICTION_RANGE = (0.3, 0.6)
"""Sliding friction of a wiping pad (cloth or sponge) on a laminate or wood tabletop: mu ~ 0.3-0.6 in engineering
friction tables. Episodes draw it uniformly from this range (``schemas.control.Randomization.table_friction``); the
trajectory optimization plans the drag at the range's middle."""
NOMINAL_WIPE_TABLE_FRICTION = sum(WIPE_TABLE_FRICTION_RANGE) / 2


class WipeParams(_SceneParams):
    """A table in front of the robot; the paper randomizes its height by +-1 cm around the nominal."""

    skill: Literal["wipe"] = "wipe"
    table_height_m: TableHeight = NOMINAL_WIPE_TABLE_HEIGHT_M
    table_friction: float = Field(NOMINAL_WIPE_TABLE_FRICTION, ge=0.05, le=1.5, description=(
        "sliding friction between the wiping hand and the tabletop (Coulomb mu)"))


class ShelfPushParams(_SceneParams):
    """A fixed shelf with a designated right-side wall and a movable box on its board."""

    skill: Literal["shelf_push"] = "shelf_push"
    box_offset_x_m: Offset = 0.0
    box_offset_y_m: Offset = 0.0
    box_mass_kg: float = Field(0.5, gt=0.0, le=5.0, description="box mass (kg)")


class BoxPickupParams(_SceneParams):
    """A table and a box; the masses differ, the boxes look the same."""

    skill: Literal["box_pickup"] = "box_pickup"
    table_height_m: TableHeight = NOMINAL_PICKUP_TABLE_HEIGHT_M
    box_mass_kg: float = Field(1.0, gt=0.0, le=5.0, description="box mass (kg); the paper uses 0.5, 1.0 and 2.0")
    box_offset_x_m: Offset = 0.0
    box_offset_y_m: Offset = 0.0


SceneParams = WipeParams | ShelfPushParams | BoxPickupParams
PARAMS_BY_SKILL: dict[str, type[_SceneParams]] = {
    "wipe": WipeParams,
    "shelf_push": ShelfPushParams,
    "box_pickup": BoxPickupParams,
}
