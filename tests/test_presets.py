"""Per-skill controller-training settings in a preset."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from schemas.control import PPOSettings
from schemas.presets import Preset, get_preset
from schemas.skills import SKILLS


def test_a_skill_entry_replaces_the_shared_settings_for_that_skill_only() -> None:
    bench = get_preset("bench")
    assert bench.fct_settings("shelf_push") == bench.fct_training_by_skill["shelf_push"] != bench.fct_training
    assert bench.fct_settings("wipe") == bench.fct_settings("box_pickup") == bench.fct_training


def test_presets_without_entries_train_every_skill_alike() -> None:
    local = get_preset("local")
    assert {local.fct_settings(skill) for skill in SKILLS} == {local.fct_training}


def test_an_unknown_skill_is_refused_with_the_allowed_names() -> None:
    local = get_preset("local")
    fields = local.model_dump(exclude={"fct_training_by_skill"})
    with pytest.raises(ValidationError, match="fct_training_by_skill names unknown skills \\['shelf'\\].*shelf_push"):
        Preset(**fields, fct_training_by_skill={"shelf": PPOSettings()})
