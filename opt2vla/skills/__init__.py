"""The three manipulation skills: scene builders (pydantic-configured) and success tests."""

from __future__ import annotations

import functools

from opt2vla.skills.box_pickup import BoxPickup
from opt2vla.skills.scene import Skill
from opt2vla.skills.shelf_push import ShelfPush
from opt2vla.skills.wipe import Wipe
from schemas.errors import ConfigError
from schemas.skills import SKILLS


@functools.cache
def get_skill(name: str) -> Skill:
    """The skill called ``name``; a clear error names the allowed skills."""
    skills: dict[str, type[Skill]] = {"wipe": Wipe, "shelf_push": ShelfPush, "box_pickup": BoxPickup}
    if name not in skills:
        raise ConfigError(f"unknown skill {name!r} (allowed: {', '.join(SKILLS)})")
    return skills[name]()
