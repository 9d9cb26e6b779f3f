"""Flow ``factory``: every stage, chained and cached stage by stage, ending in a dataset release."""

from __future__ import annotations

from typing import Annotated

from prefect import flow
from prefect.artifacts import create_markdown_artifact
from pydantic import Field

from flows.params import DEFAULT_STORE, Cluster, Preset, Store
from flows.release import release
from flows.to_generation import to_generation
from flows.vla_training import vla_training
from opt2vla import progress
from schemas.presets import get_preset
from schemas.skills import SKILLS
from storage import open_store
from tasks.release import release_markdown
from tasks.to_generation import existing_library


@flow(name="factory", log_prints=True)
def factory(preset: Preset = "local", store: Store = DEFAULT_STORE, cluster: Cluster = None,
            vla: Annotated[bool, Field(description="fine-tune the preset's VLA variants on the new release")] = True
            ) -> dict:
    """TO libraries -> FCT controllers -> rollout shards -> release -> VLA planners. A stage whose artifacts all
    exist is not started. (MO and FC controllers are for the force-tracking comparison: ``opt2vla stage fct``.)
    Its run shows the release's summary as a markdown artifact (``factory-summary``). Returns the release's version
    record."""
    settings = get_preset(preset)
    cached = {s: existing_library(settings.to_generation[s], store) for s in SKILLS}
    missing = [s for s, ref in cached.items() if ref is None]
    if missing:
        to_generation(preset=preset, store=store, cluster=cluster, skills=missing)
    else:
        progress.step("to_generation: every reference library is cached")
    record = release(preset=preset, store=store, cluster=cluster)
    if vla:
        vla_training(preset=preset, store=store, release=f"{record['name']}@{record['version']}")
    create_markdown_artifact(release_markdown(record, open_store(store)), key="factory-summary",
                             description="the release this run published (or found unchanged)")
    return record
