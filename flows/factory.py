"""Flow ``factory``: every stage that exists, chained and cached stage by stage."""

from __future__ import annotations

from prefect import flow
from pydantic import BaseModel, Field

from flows.to_generation import ToGenerationParams, to_generation
from schemas.artifacts import ArtifactRef
from schemas.skills import SKILLS


class FactoryParams(BaseModel):
    preset: str = Field("local", description="smoke, local, bench or paper")
    store: str = Field(".factory/store", description="object store URL: a path, file:///..., or s3://bucket/prefix")


DEFAULT_FACTORY_PARAMS = FactoryParams()


@flow(name="factory", log_prints=True)
def factory(params: FactoryParams = DEFAULT_FACTORY_PARAMS) -> dict[str, dict[str, ArtifactRef]]:
    """The whole chain on one preset. Today: TO generation."""
    libraries = to_generation(ToGenerationParams(preset=params.preset, skills=list(SKILLS), store=params.store))
    return {"to_generation": libraries}
