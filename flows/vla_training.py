"""Flow ``vla_training``: a release's frozen features, then the preset's planner variants trained on them."""

from __future__ import annotations

import os
from typing import Annotated

from prefect import flow
from pydantic import Field

from flows.params import DEFAULT_STORE, Preset, Store
from opt2vla import progress
from schemas.artifacts import ArtifactRef
from schemas.presets import get_preset
from storage import open_store
from storage.releases import resolve_release
from tasks.vla import compute_release_features, train_vla

os.environ.setdefault("OMP_NUM_THREADS", "1")

ReleaseSpec = Annotated[str | None, Field(description="NAME or NAME@VERSION; default: the preset's release, latest")]
VlaVariants = Annotated[list[str] | None, Field(description="C0-C8; default: the preset's")]


@flow(name="vla_training", log_prints=True)
def vla_training(preset: Preset = "local", store: Store = DEFAULT_STORE, release: ReleaseSpec = None,
                 variants: VlaVariants = None) -> dict[str, ArtifactRef]:
    """Features once per release (cached), then one training per planner, one after another (each uses both
    cores): every variant asked for, at each of its training seeds (``VlaTrainingConfig.seeds``: ``C7``, ``C7@1``,
    …). Returns the features and every planner's artifact."""
    settings = get_preset(preset)
    runs = settings.vla.runs(variants)
    record = resolve_release(open_store(store), release or settings.release.name)
    features = compute_release_features(record, settings.vla.model, store, settings.seed,
                                        settings.vla.torch_threads)
    refs = {"features": features}
    for run in runs:
        refs[run] = train_vla(run, settings.vla, record, features, store)
        progress.step(f"{run}: {refs[run].digest[:12]}: {progress.summary_text(refs[run].summary)}")
    return refs
