"""Flow ``factory``: every stage, chained and cached stage by stage, ending in a dataset release."""

from __future__ import annotations

from prefect import flow
from prefect.artifacts import create_markdown_artifact
from pydantic import Field

from flows.params import StageParams
from flows.release import ReleaseParams, release
from flows.to_generation import ToGenerationParams, to_generation
from flows.vla_training import VlaTrainingParams, vla_training
from opt2vla import progress
from schemas.presets import get_preset
from schemas.skills import SKILLS
from storage import open_store
from tasks.release import release_markdown
from tasks.to_generation import existing_library


class FactoryParams(StageParams):
    vla: bool = Field(True, description="fine-tune the preset's VLA variants on the new release")


DEFAULT_FACTORY_PARAMS = FactoryParams()


@flow(name="factory", log_prints=True)
def factory(params: FactoryParams = DEFAULT_FACTORY_PARAMS) -> dict:
    """TO libraries -> FCT controllers -> rollout shards -> release -> VLA planners. A stage whose artifacts all
    exist is not started. (MO and FC controllers are for the force-tracking comparison: ``opt2vla stage fct``.)
    Its run shows the release's summary as a markdown artifact (``factory-summary``). Returns the release's version
    record."""
    preset = get_preset(params.preset)
    cached = {s: existing_library(preset.to_generation[s], params.store) for s in SKILLS}
    missing = [s for s, ref in cached.items() if ref is None]
    if missing:
        to_generation(ToGenerationParams(**params.shared(), skills=missing))
    else:
        progress.step("to_generation: every reference library is cached")
    record = release(ReleaseParams(**params.shared()))
    if params.vla:
        vla_training(VlaTrainingParams(preset=params.preset, release=f"{record['name']}@{record['version']}",
                                       store=params.store))
    create_markdown_artifact(release_markdown(record, open_store(params.store)), key="factory-summary",
                             description="the release this run published (or found unchanged)")
    return record
