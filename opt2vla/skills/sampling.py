"""Seeded sampling of scene parameters around each skill's nominal scene (the paper's scene variation)."""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel

from opt2vla.skills import get_skill
from schemas.errors import validated


def sample_params(skill: str, seed: int, **overrides: object) -> BaseModel:
    """Scene parameters drawn with ``seed``: one of the five appearances, then the skill's variation
    (``Skill.sample_variation``). ``overrides`` fix any field (validated like every config)."""
    sk = get_skill(skill)
    rng = np.random.default_rng(seed)
    values: dict[str, object] = {"appearance": int(rng.integers(5))} | sk.sample_variation(rng)
    values.update({k: v for k, v in overrides.items() if v is not None})
    return validated(sk.params_type, values)
