"""Flow ``release``: the preset's rollout shards (recorded first where missing) published as a versioned dataset."""

from __future__ import annotations

from prefect import flow
from pydantic import Field, field_validator

from flows.params import StageParams
from flows.rollouts import RolloutParams, rollouts
from opt2vla import progress
from schemas.control import Variant
from schemas.presets import get_preset
from schemas.skills import SKILLS, SkillName
from storage.releases import check_publish_version
from tasks.fct_training import existing_controller
from tasks.release import build_release, release_headline
from tasks.to_generation import existing_library


class ReleaseParams(StageParams):
    skills: list[SkillName] = Field(list(SKILLS), description="skills in the release")
    version: str | None = Field(None, description="version to publish (default: the next vN; refused if it exists)")

    @field_validator("version")
    @classmethod
    def _publishable(cls, version: str | None) -> str | None:
        return None if version is None else check_publish_version(version)  # refused before the run starts


DEFAULT_RELEASE_PARAMS = ReleaseParams()


@flow(name="release", log_prints=True)
def release(params: ReleaseParams = DEFAULT_RELEASE_PARAMS) -> dict:
    """Aggregate the shards into LeRobot v3.0, export GR00T v2.1, collect MCAP logs, write the card, publish."""
    preset = get_preset(params.preset)
    shards = rollouts(RolloutParams(**params.shared(), skills=params.skills))
    libraries = {s: existing_library(preset.to_generation[s], params.store) for s in params.skills}
    controllers = {s: existing_controller(s, Variant.FCT, preset.fct_settings(s), libraries[s], params.store)
                   for s in params.skills}
    record = build_release(preset.release, params.preset, preset.seed, shards, libraries, controllers,
                           params.store, params.version)
    progress.step(release_headline(record))
    return record
