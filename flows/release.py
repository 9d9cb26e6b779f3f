"""Flow ``release``: the preset's rollout shards (recorded first where missing) published as a versioned dataset."""

from __future__ import annotations

from typing import Annotated

from prefect import flow
from pydantic import AfterValidator, Field

from flows.params import ALL_SKILLS, DEFAULT_STORE, Cluster, Preset, Skills, Store
from flows.rollouts import rollouts
from opt2vla import progress
from schemas.control import Variant
from schemas.presets import get_preset
from storage.releases import check_publish_version
from tasks.fct_training import existing_controller
from tasks.release import build_release, release_headline
from tasks.to_generation import existing_library


def _publishable(version: str | None) -> str | None:
    return None if version is None else check_publish_version(version)


Version = Annotated[str | None, AfterValidator(_publishable), Field(
    description="version to publish (default: the next vN; refused if it exists)")]
"""Checked by Prefect before the run starts."""


@flow(name="release", log_prints=True)
def release(preset: Preset = "local", store: Store = DEFAULT_STORE, cluster: Cluster = None,
            skills: Skills = ALL_SKILLS, version: Version = None) -> dict:
    """Aggregate the shards into LeRobot v3.0, export GR00T v2.1, collect MCAP logs, write the card, publish."""
    settings = get_preset(preset)
    shards = rollouts(preset=preset, store=store, cluster=cluster, skills=skills)
    libraries = {s: existing_library(settings.to_generation[s], store) for s in skills}
    controllers = {s: existing_controller(s, Variant.FCT, settings.fct_settings(s), libraries[s], store)
                   for s in skills}
    record = build_release(settings.release, preset, settings.seed, shards, libraries, controllers, store, version)
    progress.step(release_headline(record))
    return record
