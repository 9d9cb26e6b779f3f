"""What every stage task does with its artifact, in one place: digest -> existing artifact -> write -> reference.

An artifact is identified by its stage, the stage's version (``opt2vla.provenance.STAGE_VERSIONS``), its config and
its upstream digests (``storage.artifact_digest``). The store is the only cache across runs: a task finds its
artifact there or computes it (Prefect's own caching, where a task has any, is keyed on the flow run)."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

from opt2vla import progress
from opt2vla.provenance import stage_version
from schemas.artifacts import ArtifactRef
from storage import artifact_digest, find_artifact, open_store, write_artifact
from storage.artifacts import ArtifactWriter


@dataclass(frozen=True)
class StageArtifact:
    stage: str
    config: dict
    upstream: dict[str, str] = field(default_factory=dict)

    @functools.cached_property
    def code_version(self) -> str:
        return stage_version(self.stage)

    @functools.cached_property
    def digest(self) -> str:
        return artifact_digest(self.stage, self.code_version, self.config, self.upstream)

    def existing(self, store_url: str, announce: str | None = None) -> ArtifactRef | None:
        """The stored artifact, if any; with ``announce``, a found one is reported as a cache hit of that name."""
        manifest = find_artifact(open_store(store_url), self.stage, self.digest)
        if manifest is None:
            return None
        if announce:
            progress.step(f"{self.stage}: cache hit {self.digest[:12]} for {announce}")
        return self.ref(manifest, store_url)

    def writer(self, store_url: str, seed: int | None) -> ArtifactWriter:
        """``with artifact.writer(store_url, seed) as w:`` add the files and the summary; the artifact appears
        complete or not at all."""
        return write_artifact(open_store(store_url), stage=self.stage, code_version=self.code_version,
                              config=self.config, seed=seed, upstream=self.upstream, digest=self.digest)

    def ref(self, manifest: dict, store_url: str) -> ArtifactRef:
        return ArtifactRef(stage=self.stage, digest=self.digest, store_url=store_url, summary=manifest["summary"])
