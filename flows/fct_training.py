"""Flow ``fct_training``: force-conditioned controllers per skill and variant, on the cached TO libraries."""

from __future__ import annotations

import os

from prefect import flow
from pydantic import Field

from flows.params import StageParams
from flows.to_generation import ToGenerationParams, to_generation
from opt2vla import progress
from schemas.artifacts import ArtifactRef
from schemas.control import Variant
from schemas.presets import get_preset
from schemas.skills import SKILLS, SkillName
from tasks.fct_training import existing_controller, train_fct_controller
from tasks.to_generation import existing_library

os.environ.setdefault("OMP_NUM_THREADS", "1")


class FctTrainingParams(StageParams):
    skills: list[SkillName] = Field(list(SKILLS), description="skills to train")
    variants: list[Variant] = Field([Variant.FCT], description=(
        "FCT (the factory's controller), MO and/or FC (Table I's baselines, trained from scratch: hours at bench)"))


DEFAULT_FCT_PARAMS = FctTrainingParams()


@flow(name="fct_training", log_prints=True)
def fct_training(params: FctTrainingParams = DEFAULT_FCT_PARAMS) -> dict[str, ArtifactRef]:
    """Train each (skill, variant) on its skill's reference library (generated first if missing): DAgger from the
    privileged teacher, then the preset's PPO iterations (none in the CPU presets).
    Trainings run one after another: each already uses both cores."""
    preset = get_preset(params.preset)
    libraries = {s: existing_library(preset.to_generation[s], params.store) for s in params.skills}
    missing = [s for s, ref in libraries.items() if ref is None]
    if missing:
        libraries |= to_generation(ToGenerationParams(**params.shared(), skills=missing))
    controllers: dict[str, ArtifactRef] = {}
    for skill in params.skills:
        for variant in params.variants:
            key = f"{skill}/{Variant(variant).value}"
            ref = existing_controller(skill, variant, preset.fct_settings(skill), libraries[skill], params.store)
            if ref is None:
                progress.step(f"{key}: no stored controller of this config, training it (controllers committed "
                              f"under results/controllers/{params.preset}/ are stored by "
                              f"`make seed-store PRESET={params.preset}`)")
                ref = train_fct_controller(skill, variant, preset.fct_settings(skill), libraries[skill], params.store,
                                           preset.seed)
            controllers[key] = ref
            progress.step(f"{key}: controller {ref.digest[:12]}: {progress.summary_text(ref.summary)}")
    return controllers
