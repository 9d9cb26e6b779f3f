"""Flow ``vla_training``: a release's frozen features, then the preset's planner variants trained on them."""

from __future__ import annotations

import os

from prefect import flow
from pydantic import Field

from flows.params import StageParams
from opt2vla import progress
from schemas.artifacts import ArtifactRef
from schemas.presets import get_preset
from schemas.vla import variant_spec
from storage import open_store
from storage.releases import resolve_release
from tasks.vla import compute_release_features, train_vla

os.environ.setdefault("OMP_NUM_THREADS", "1")


class VlaTrainingParams(StageParams):
    release: str | None = Field(None, description="NAME or NAME@VERSION; default: the preset's release, latest")
    variants: list[str] | None = Field(None, description="C0-C8; default: the preset's")


DEFAULT_VLA_PARAMS = VlaTrainingParams()


@flow(name="vla_training", log_prints=True)
def vla_training(params: VlaTrainingParams = DEFAULT_VLA_PARAMS) -> dict[str, ArtifactRef]:
    """Features once per release (cached), then one training per variant, one after another (each uses both
    cores). Returns the features and every variant's artifact."""
    preset = get_preset(params.preset)
    variants = params.variants or list(preset.vla.variants)
    for name in variants:
        variant_spec(name)
    release = resolve_release(open_store(params.store), params.release or preset.release.name)
    features = compute_release_features(release, preset.vla.model, params.store, preset.seed,
                                        preset.vla.torch_threads)
    refs = {"features": features}
    for variant in variants:
        refs[variant] = train_vla(variant, preset.vla, release, features, params.store)
        progress.step(f"{variant}: {refs[variant].digest[:12]}: {progress.summary_text(refs[variant].summary)}")
    return refs
