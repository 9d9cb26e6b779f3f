"""The manipulation skills: each one module with its scene builder (pydantic-configured), scene variation, scored
hands and success test, registered by name (``scene.register_skill``)."""

from __future__ import annotations

import functools

from opt2vla.skills import box_pickup, shelf_push, wipe  # noqa: F401  (each registers its skill)
from opt2vla.skills.scene import Skill, registered_skills
from schemas.errors import ConfigError
from schemas.skills import SKILLS


def skill_names() -> list[str]:
    """The factory's skills in their configured order, then any other registered skill."""
    names = registered_skills()
    return [s for s in SKILLS if s in names] + [s for s in names if s not in SKILLS]


@functools.cache
def get_skill(name: str) -> Skill:
    """The skill called ``name``; a clear error names the allowed skills."""
    skills = registered_skills()
    if name not in skills:
        raise ConfigError(f"unknown skill {name!r} (allowed: {', '.join(skill_names())})")
    return skills[name]()
