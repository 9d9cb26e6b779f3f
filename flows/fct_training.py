"""Flow ``fct_training``: force-conditioned controllers per skill and variant, on the cached TO libraries."""

from __future__ import annotations

import os
from typing import Annotated

from prefect import flow
from pydantic import Field

from flows.params import ALL_SKILLS, DEFAULT_STORE, Cluster, Preset, Skills, Store
from flows.to_generation import to_generation
from opt2vla import progress
from schemas.artifacts import ArtifactRef
from schemas.control import Variant
from schemas.presets import get_preset
from tasks.fct_training import existing_controller, train_fct_controller
from tasks.to_generation import existing_library

os.environ.setdefault("OMP_NUM_THREADS", "1")


Variants = Annotated[list[Variant], Field(description=(
    "FCT (the factory's controller), MO and/or FC (Table I's baselines, trained from scratch: hours at bench)"))]
FCT_ONLY: list[Variant] = [Variant.FCT]
"""The default variants: what the factory needs (never mutated)."""


@flow(name="fct_training", log_prints=True)
def fct_training(preset: Preset = "local", store: Store = DEFAULT_STORE, cluster: Cluster = None,
                 skills: Skills = ALL_SKILLS, variants: Variants = FCT_ONLY) -> dict[str, ArtifactRef]:
    """Train each (skill, variant) on its skill's reference library (generated first if missing): DAgger from the
    privileged teacher, then the preset's PPO iterations (none in the CPU presets).
    Trainings run one after another: each already uses both cores."""
    settings = get_preset(preset)
    libraries = {s: existing_library(settings.to_generation[s], store) for s in skills}
    missing = [s for s, ref in libraries.items() if ref is None]
    if missing:
        libraries |= to_generation(preset=preset, store=store, cluster=cluster, skills=missing)
    controllers: dict[str, ArtifactRef] = {}
    for skill in skills:
        for variant in variants:
            key = f"{skill}/{Variant(variant).value}"
            ref = existing_controller(skill, variant, settings.fct_settings(skill), libraries[skill], store)
            if ref is None:
                progress.step(f"{key}: no stored controller of this config, training it (controllers committed "
                              f"under results/controllers/{preset}/ are stored by `make seed-store PRESET={preset}`)")
                ref = train_fct_controller(skill, variant, settings.fct_settings(skill), libraries[skill], store,
                                           settings.seed)
            controllers[key] = ref
            progress.step(f"{key}: controller {ref.digest[:12]}: {progress.summary_text(ref.summary)}")
    return controllers
