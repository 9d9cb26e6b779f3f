"""Flow ``to_generation``: the reference library of each skill, cached by artifact digest."""

from __future__ import annotations

import os

# One OpenMP thread per worker process: Crocoddyl and Pinocchio with the default thread count ran a 1 s solve in
# 23 s with two workers on two cores. Set before the process pool spawns its workers, which inherit it.
os.environ.setdefault("OMP_NUM_THREADS", "1")

from prefect import flow, unmapped

from flows.params import ALL_SKILLS, DEFAULT_STORE, Cluster, Preset, Skills, Store, task_runner
from flows.progress import wait_with_progress
from opt2vla import progress
from schemas.artifacts import ArtifactRef
from schemas.presets import get_preset
from tasks.to_generation import existing_library, groups_of, publish_reference_library, solve_trajectory_group


@flow(name="to_generation", log_prints=True)
def to_generation(preset: Preset = "local", store: Store = DEFAULT_STORE, cluster: Cluster = None,
                  skills: Skills = ALL_SKILLS) -> dict[str, ArtifactRef]:
    """Solve every (scene, force) case of each skill's grid with whole-body TO; publish one library per skill.
    A skill whose library already exists for the same inputs is not recomputed."""
    settings = get_preset(preset)
    refs: dict[str, ArtifactRef] = {}
    with task_runner(cluster, store) as runner:
        pending = {}
        for skill in skills:
            config = settings.to_generation[skill]
            existing = existing_library(config, store)
            if existing is not None:
                progress.step(f"{skill}: cached reference library {existing.digest[:12]}")
                refs[skill] = existing
                continue
            pending[skill] = (config, runner.map(solve_trajectory_group, {"cases": groups_of(config),
                                                                          "solver": unmapped(config.solver)}))
        wait_with_progress([f for _, futures in pending.values() for f in futures], key="to-generation-progress",
                           what="trajectory groups solved")
        for skill, (config, futures) in pending.items():
            refs[skill] = publish_reference_library(config, [f.result() for f in futures], store, settings.seed)
            progress.step(f"{skill}: published reference library {refs[skill].digest[:12]}: "
                          f"{progress.summary_text(refs[skill].summary)}")
    return refs
