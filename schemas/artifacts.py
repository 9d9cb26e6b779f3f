"""References to stored artifacts: what a stage returns and a Prefect task persists (small, JSON)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class ArtifactRef(BaseModel):
    model_config = ConfigDict(frozen=True)

    stage: str
    digest: str
    store_url: str
    summary: dict = {}

    @property
    def key_prefix(self) -> str:
        return f"artifacts/{self.stage}/{self.digest}/"
