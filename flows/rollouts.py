"""Flow ``rollouts``: each skill's episode plan recorded, success-gated, by the preset's recorder (the FCT controller
or the privileged teacher; the FCT controller is trained either way and travels in the release's provenance), one
Prefect task per shard, mapped on two worker processes; shards whose artifact exists are not recorded again."""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

from prefect import flow

from flows.fct_training import fct_training
from flows.params import ALL_SKILLS, DEFAULT_STORE, Cluster, Preset, Skills, Store, task_runner
from flows.progress import wait_with_progress
from opt2vla import progress
from opt2vla.rollouts.plan import plan_episodes, shards_of
from schemas.artifacts import ArtifactRef
from schemas.control import Variant
from schemas.presets import get_preset
from tasks.fct_training import existing_controller
from tasks.rollouts import existing_shard, record_rollout_shard
from tasks.to_generation import existing_library, load_library


@flow(name="rollouts", log_prints=True)
def rollouts(preset: Preset = "local", store: Store = DEFAULT_STORE, cluster: Cluster = None,
             skills: Skills = ALL_SKILLS) -> dict[str, list[ArtifactRef]]:
    """Record every shard of each skill (training the FCT controller first if it is missing)."""
    settings = get_preset(preset)
    libraries = {s: existing_library(settings.to_generation[s], store) for s in skills}
    controllers = {s: existing_controller(s, Variant.FCT, settings.fct_settings(s), ref, store) if ref else None
                   for s, ref in libraries.items()}
    missing = [s for s, ref in controllers.items() if ref is None]
    if missing:
        trained = fct_training(preset=preset, store=store, cluster=cluster, skills=missing, variants=[Variant.FCT])
        libraries |= {s: existing_library(settings.to_generation[s], store) for s in missing}
        controllers |= {s: trained[f"{s}/FCT"] for s in missing}
    config = settings.rollouts
    refs: dict[str, list] = {}
    with task_runner(cluster, store) as runner:
        pending = []
        for skill in skills:
            plan = shards_of(plan_episodes(load_library(libraries[skill]), config.episodes, config.seed),
                             config.episodes_per_shard)
            refs[skill] = []
            for shard, specs in enumerate(plan):
                ref = existing_shard(skill, shard, specs, config, libraries[skill], controllers[skill], store)
                if ref is None:
                    ref = runner.submit(record_rollout_shard, {
                        "skill": skill, "shard": shard, "specs": specs, "config": config,
                        "library": libraries[skill], "controller": controllers[skill], "store_url": store})
                    pending.append(ref)
                refs[skill].append(ref)
        progress.step(f"rollouts: {sum(map(len, refs.values())) - len(pending)} shards cached, {len(pending)} to "
                      "record")
        wait_with_progress(pending, key="rollouts-progress", what="rollout shards recorded")
        return {skill: [r if isinstance(r, ArtifactRef) else r.result() for r in shards]
                for skill, shards in refs.items()}
