"""Seeded sampling of scene parameters around each skill's nominal scene (the paper's scene variation)."""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel

from schemas.errors import validated
from schemas.skills import (
    NOMINAL_PICKUP_TABLE_HEIGHT_M,
    NOMINAL_WIPE_TABLE_HEIGHT_M,
    PARAMS_BY_SKILL,
    PICKUP_BOX_MASSES_KG,
)

TABLE_HEIGHT_JITTER_M = 0.01
BOX_PLACEMENT_JITTER_M = 0.03


def sample_params(skill: str, seed: int, **overrides: object) -> BaseModel:
    """Scene parameters drawn with ``seed``: appearance, tabletop height +-1 cm, box placement +-3 cm and, for
    pickup, one of the paper's masses. ``overrides`` fix any field (validated like every config)."""
    rng = np.random.default_rng(seed)
    values: dict[str, object] = {"appearance": int(rng.integers(5))}
    if skill == "wipe":
        values["table_height_m"] = NOMINAL_WIPE_TABLE_HEIGHT_M + rng.uniform(-1, 1) * TABLE_HEIGHT_JITTER_M
    else:
        values["box_offset_x_m"] = float(rng.uniform(-1, 1) * BOX_PLACEMENT_JITTER_M)
        values["box_offset_y_m"] = float(rng.uniform(-1, 1) * BOX_PLACEMENT_JITTER_M)
    if skill == "box_pickup":
        values["table_height_m"] = NOMINAL_PICKUP_TABLE_HEIGHT_M + rng.uniform(-1, 1) * TABLE_HEIGHT_JITTER_M
        values["box_mass_kg"] = float(rng.choice(PICKUP_BOX_MASSES_KG))
    values.update({k: v for k, v in overrides.items() if v is not None})
    return validated(PARAMS_BY_SKILL[skill], values)
