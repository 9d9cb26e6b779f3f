"""Flow ``factory``: every stage that exists, chained and cached stage by stage."""

from __future__ import annotations

from prefect import flow
from pydantic import BaseModel, Field

from flows.to_generation import ToGenerationParams, to_generation
from schemas.artifacts import ArtifactRef
from schemas.presets import get_preset
from schemas.skills import SKILLS
from tasks.to_generation import existing_library


class FactoryParams(BaseModel):
    preset: str = Field("local", description="smoke, local, bench or paper")
    store: str = Field(".factory/store", description="object store URL: a path, file:///..., or s3://bucket/prefix")


DEFAULT_FACTORY_PARAMS = FactoryParams()


@flow(name="factory", log_prints=True)
def factory(params: FactoryParams = DEFAULT_FACTORY_PARAMS) -> dict[str, dict[str, ArtifactRef]]:
    """The whole chain on one preset. Today: TO generation. A stage whose artifacts all exist is not started."""
    preset = get_preset(params.preset)
    cached = {s: existing_library(preset.to_generation[s], params.store) for s in SKILLS}
    missing = [s for s, ref in cached.items() if ref is None]
    libraries = {s: ref for s, ref in cached.items() if ref is not None}
    if missing:
        libraries |= to_generation(ToGenerationParams(preset=params.preset, skills=missing, store=params.store))
    else:
        print("to_generation: every reference library is cached")
    return {"to_generation": {s: libraries[s] for s in SKILLS}}
