"""What every flow's parameters share: the preset and the store (the first fields of each deployment's form)."""

from __future__ import annotations

from pydantic import BaseModel, Field

DEFAULT_SCHEDULE = "0 3 * * 1"
"""The factory deployment's rebuild schedule (cron: Mondays 03:00); ``deploy/prefect.yaml`` says the same."""


class StageParams(BaseModel):
    preset: str = Field("local", description="smoke, local, bench or paper")
    store: str = Field(".factory/store", description="object store URL: a path, file:///..., or s3://bucket/prefix")
