"""``opt2vla bench shards --cluster dask``: the same rollout shards recorded on a real Dask cluster (scheduler and
workers as separate processes on loopback, ``deploy/dask/``) with 1 worker and with 2, against a real SeaweedFS
store, and on the local process pool as the reference for what they write."""

from __future__ import annotations

import os
import time

from prefect import flow
from prefect.futures import wait

from flows.dask_loopback import loopback_cluster
from flows.fct_training import fct_training
from flows.params import task_runner
from flows.to_generation import to_generation
from opt2vla.rollouts.plan import plan_episodes, shards_of
from schemas.artifacts import ArtifactRef
from schemas.control import Variant
from schemas.presets import get_preset
from storage import list_artifacts, open_store
from storage.artifacts import artifact_prefix
from storage.seaweed import seaweed_server
from tasks.rollouts import STAGE, record_rollout_shard
from tasks.to_generation import load_library

PRESET = "smoke"


@flow(name="bench_shards", log_prints=True)
def record_shards(skill: str, n_shards: int, store: str, cluster: str | None) -> list[ArtifactRef]:
    """``n_shards`` one-episode shards of the smoke preset's ``skill`` on ``cluster`` (None: the local pool)."""
    preset = get_preset(PRESET)
    library = to_generation(preset=PRESET, store=store, skills=[skill])[skill]
    controller = fct_training(preset=PRESET, store=store, skills=[skill], variants=[Variant.FCT])[f"{skill}/FCT"]
    config = preset.rollouts.model_copy(update={"episodes": n_shards, "episodes_per_shard": 1,
                                                "simulations_per_batch": 1})
    plan = shards_of(plan_episodes(load_library(library), n_shards, config.seed), 1)
    with task_runner(cluster, store) as runner:
        futures = [runner.submit(record_rollout_shard, {"skill": skill, "shard": k, "specs": specs,
                                                        "config": config, "library": library,
                                                        "controller": controller, "store_url": store})
                   for k, specs in enumerate(plan)]
        wait(futures)
        return [f.result() for f in futures]


def bench_dask_shards(skill: str, n_shards: int) -> dict:
    """Wall time of the shards on 1 and 2 Dask workers (each warmed up by one shard first), their artifact
    digests and files against the local pool's. Runs inside a Prefect server (the CLI's ``run_flow``)."""
    with seaweed_server() as s3:
        os.environ.update({"AWS_ACCESS_KEY_ID": s3.access_key, "AWS_SECRET_ACCESS_KEY": s3.secret_key,
                           "AWS_DEFAULT_REGION": s3.region, "AWS_ENDPOINT_URL_S3": s3.endpoint_url})
        store = f"s3://{s3.bucket}/bench-shards"
        reference = _files(store, record_shards(skill, n_shards, store, None))
        seconds, same_digests, same_files = {}, True, True
        with loopback_cluster(workers=1) as cluster:
            for workers in (1, 2):
                if workers == 2:
                    cluster.add_worker()
                _drop(store, reference)
                record_shards(skill, workers, store, cluster.address)  # warm: imports and first simulation
                _drop(store, reference)
                start = time.perf_counter()
                refs = record_shards(skill, n_shards, store, cluster.address)
                seconds[workers] = time.perf_counter() - start
                files = _files(store, refs)
                same_digests &= files.keys() == reference.keys()
                same_files &= files == reference
    return {"skill": skill, "shards": n_shards, "one_worker_s": seconds[1], "two_workers_s": seconds[2],
            "speedup": seconds[1] / seconds[2], "workers": 2, "same_digests": same_digests,
            "same_files": same_files}


def _files(store: str, refs: list[ArtifactRef]) -> dict[str, dict]:
    """Per shard digest, its files' sizes and checksums."""
    manifests = {m["digest"]: m for m in list_artifacts(open_store(store), STAGE)}
    return {ref.digest: manifests[ref.digest]["files"] for ref in refs}


def _drop(store: str, shards: dict[str, dict]) -> None:
    """Delete the shard artifacts, so that the next run records them again."""
    opened = open_store(store)
    for digest in shards:
        opened.delete_prefix(artifact_prefix(STAGE, digest))
