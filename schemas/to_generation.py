"""The TO-generation stage: which trajectories to solve (the force and scene grid) and how."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from schemas.skills import PICKUP_BOX_MASSES_KG, TABLE_HEIGHT_RANGE_M
from schemas.trajopt import TrajOptConfig

FORCE_RANGE_N = (0.0, 20.0)
PICKUP_MIN_FORCE_N: dict[float, float] = {0.5: 3.0, 1.0: 5.0, 2.0: 10.0}
"""The paper's grasp-force ranges per box mass (the squeeze must carry half the weight by friction)."""

Force = float
WIPE_DURATION_S = 15.2
PICKUP_DURATION_S = 20.0
SHELF_DURATION_S = 15.0
"""The paper's episode lengths: wiping references end at 15.3-15.6 s (repetitive back-and-forth strokes), pickup
episodes run 20 s (lift, then hold), shelf pushes 15 s (push, then press against the wall)."""


class _Grid(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    forces_n: tuple[Force, ...] = Field(min_length=1, description="prescribed contact forces (N), 0-20")

    @model_validator(mode="after")
    def _forces_in_range(self) -> _Grid:
        bad = [f for f in self.forces_n if not FORCE_RANGE_N[0] <= f <= FORCE_RANGE_N[1]]
        if bad:
            raise ValueError(f"forces_n {bad} outside the allowed range {FORCE_RANGE_N[0]}-{FORCE_RANGE_N[1]} N")
        return self


class WipeGrid(_Grid):
    table_heights_m: tuple[float, ...] = Field((0.67,), min_length=1, description="tabletop heights (m)")
    stroke_angles_deg: tuple[float, ...] = Field((0.0,), min_length=1, description="stroke directions vs forward")
    duration_s: float = Field(WIPE_DURATION_S, ge=5.2, le=30.0, description=(
        "reference length (s): as many 2 s double strokes as fit after the 2.2 s approach and the two half strokes"))

    @model_validator(mode="after")
    def _heights_in_range(self) -> WipeGrid:
        bad = [h for h in self.table_heights_m if not TABLE_HEIGHT_RANGE_M[0] <= h <= TABLE_HEIGHT_RANGE_M[1]]
        if bad:
            raise ValueError(f"table_heights_m {bad} outside the allowed range {TABLE_HEIGHT_RANGE_M} m")
        return self


class ShelfPushGrid(_Grid):
    box_offsets_m: tuple[tuple[float, float], ...] = Field(((0.0, 0.0),), min_length=1,
                                                           description="box start offsets (x, y) (m)")
    duration_s: float = Field(SHELF_DURATION_S, ge=6.2, le=30.0, description=(
        "reference length (s): the press against the wall lasts from the push's end (4.2 s) to here"))


class BoxPickupGrid(_Grid):
    masses_kg: tuple[float, ...] = Field(PICKUP_BOX_MASSES_KG, min_length=1, description="box masses (kg)")
    box_offsets_m: tuple[tuple[float, float], ...] = Field(((0.0, 0.0),), min_length=1,
                                                           description="box offsets (x, y) (m)")
    duration_s: float = Field(PICKUP_DURATION_S, ge=5.6, le=30.0, description=(
        "reference length (s): the box is held lifted from the lift's end (3.6 s) to here"))


class ToGenerationConfig(BaseModel):
    """One skill's reference library: its grid and the solver settings."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    skill: Literal["wipe", "shelf_push", "box_pickup"]
    grid: WipeGrid | ShelfPushGrid | BoxPickupGrid
    solver: TrajOptConfig = TrajOptConfig()

    @model_validator(mode="after")
    def _grid_matches_skill(self) -> ToGenerationConfig:
        expected = {"wipe": WipeGrid, "shelf_push": ShelfPushGrid, "box_pickup": BoxPickupGrid}[self.skill]
        if not isinstance(self.grid, expected):
            raise ValueError(f"grid of skill {self.skill!r} must be a {expected.__name__}")
        return self
