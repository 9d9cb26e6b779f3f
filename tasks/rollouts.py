"""Prefect task of the rollouts stage: record one shard of a skill's episode plan as an artifact (a LeRobot v3.0
shard dataset written with LeRobot's writer, one MCAP per episode, the episodes' metadata).

The artifact appears only complete (manifest last), so a shard killed mid-episode leaves nothing behind, and its
rerun records the same episodes: the plan and the seeds are functions of the shard's config."""

from __future__ import annotations

from pathlib import Path

import torch
from prefect import task
from prefect.cache_policies import NO_CACHE

from opt2vla.control.rollout import policy_actor, teacher_actor
from opt2vla.rollouts.recorder import EpisodeSpec
from opt2vla.rollouts.shard import record_shard
from schemas.artifacts import ArtifactRef
from schemas.dataset import RolloutConfig
from storage import open_store
from storage.atomic import scratch_folder
from tasks.quiet import quiet_media_and_progress
from tasks.stage import StageArtifact
from tasks.to_generation import load_library

STAGE = "rollouts"


def shard_artifact(skill: str, shard: int, specs: list[EpisodeSpec], config: RolloutConfig, library: ArtifactRef,
                   controller: ArtifactRef) -> StageArtifact:
    return StageArtifact(
        STAGE,
        {"skill": skill, "shard": shard, "episodes": [vars(s) for s in specs],
         "simulations_per_batch": config.simulations_per_batch, "seed": config.seed,
         "max_attempts": config.max_attempts, "recorder": config.recorder},
        {"to_generation": library.digest, "fct_training": controller.digest})


def existing_shard(skill: str, shard: int, specs: list[EpisodeSpec], config: RolloutConfig, library: ArtifactRef,
                   controller: ArtifactRef, store_url: str) -> ArtifactRef | None:
    return shard_artifact(skill, shard, specs, config, library, controller).existing(store_url)


@task(name="record-rollout-shard", cache_policy=NO_CACHE, persist_result=False,
      task_run_name="record {skill} shard {shard}")
def record_rollout_shard(skill: str, shard: int, specs: list[EpisodeSpec], config: RolloutConfig,
                         library: ArtifactRef, controller: ArtifactRef, store_url: str) -> ArtifactRef:
    quiet_media_and_progress()
    store = open_store(store_url)
    artifact = shard_artifact(skill, shard, specs, config, library, controller)
    with scratch_folder() as tmp:
        folder = Path(tmp)
        store.get_file(f"{controller.key_prefix}policy.pt", folder / "inputs" / "policy.pt")
        references = load_library(library)
        act = (teacher_actor if config.recorder == "teacher"
               else policy_actor(torch.jit.load(str(folder / "inputs" / "policy.pt"))))
        summaries, attempts = record_shard(
            skill, shard, specs, references, act, config.simulations_per_batch, config.seed, folder / "shard",
            config.max_attempts, metadata={"recorder": config.recorder, "controller": controller.digest,
                                           "library": library.digest}, camera_format=config.mcap_camera)
        with artifact.writer(store_url, config.seed) as writer:
            for path in sorted(p for p in (folder / "shard").rglob("*") if p.is_file()):
                writer.add_file(path.relative_to(folder / "shard").as_posix(), path)
            writer.summary.update({
                "skill": skill, "shard": shard, "episodes": len(summaries), "planned": len(specs),
                "attempts": len(attempts), "yield": len(summaries) / len(attempts),
                "frames": sum(s["frames"] for s in summaries),
                "fall_rate": sum(a["fell"] for a in attempts) / len(attempts)})
    return artifact.ref(writer.manifest, store_url)
