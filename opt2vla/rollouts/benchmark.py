"""Benchmarks of the recording side: the dataset writer against LeRobot's native path on the same frames, and
rollout shards on one worker process against two."""

from __future__ import annotations

import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from opt2vla.control.env import ForceTrackingEnv
from opt2vla.control.references import ReferenceLibrary
from opt2vla.control.rollout import teacher_actor
from opt2vla.dataset.lerobot_writer import G1_LAYOUT, aggregate, write_episodes
from opt2vla.rollouts.plan import plan_episodes, shards_of
from opt2vla.rollouts.recorder import EpisodeSpec, record_batch
from opt2vla.rollouts.shard import record_shard


def _zero_actor(env: ForceTrackingEnv, obs: TensorDict) -> torch.Tensor:
    """Shard throughput does not depend on the actions; the default pose keeps every episode to its full length."""
    return torch.zeros(len(obs), 29)


def _write_shard(args: tuple[Path, Path, str]) -> Path:
    frames_file, root, repo_id = args
    data = np.load(frames_file, allow_pickle=True)
    episodes = [(dict(data[f"e{k}"].item()), str(data[f"t{k}"])) for k in range(int(data["n"]))]
    return write_episodes(episodes, root, repo_id, G1_LAYOUT)


def bench_write(library: ReferenceLibrary, skill: str, n_episodes: int = 8) -> dict:
    """Frames/s of our path (two shards written in parallel with streaming encoding, then LeRobot's aggregation)
    vs LeRobot's own add_frame/save_episode (PNG frames, encoded at save_episode) on the same recorded frames."""
    [recorded] = record_batch(skill, library, _zero_actor, [EpisodeSpec(0, 0, 0)], seed=0)
    episodes = [(recorded.frames, recorded.prompt)] * n_episodes
    frames = n_episodes * len(recorded.frames["image"])
    with tempfile.TemporaryDirectory(prefix="bench_write_") as tmp:
        root = Path(tmp)
        start = time.perf_counter()
        write_episodes(episodes, root / "native", "bench/native", G1_LAYOUT, streaming=False)
        native_s = time.perf_counter() - start
        halves = [episodes[: n_episodes // 2], episodes[n_episodes // 2:]]
        jobs = []
        for k, half in enumerate(halves):
            np.savez(root / f"half{k}.npz", n=len(half), **{f"e{i}": np.array(e, dtype=object)
                                                              for i, (e, _) in enumerate(half)},
                     **{f"t{i}": t for i, (_, t) in enumerate(half)})
            jobs.append((root / f"half{k}.npz", root / f"shard{k}", f"bench/shard{k}"))
        with ProcessPoolExecutor(max_workers=2) as pool:
            warm = [(root / f"half{k}.npz", root / f"warm{k}", f"bench/warm{k}") for k in range(2)]
            list(pool.map(_write_shard, warm))  # the workers' imports and first encoder start, outside the timing
            start = time.perf_counter()
            roots = list(pool.map(_write_shard, jobs))
            aggregate(roots, ["bench/shard0", "bench/shard1"], root / "merged", "bench/merged")
            ours_s = time.perf_counter() - start
    return {"skill": skill, "episodes": n_episodes, "frames": frames, "frames_per_s": frames / ours_s,
            "lerobot_native_frames_per_s": frames / native_s, "ratio": native_s / ours_s}


def _shard_job(args: tuple[str, ReferenceLibrary, list[EpisodeSpec], int, Path]) -> float:
    skill, library, specs, shard, out = args
    os.environ["OMP_NUM_THREADS"] = "1"
    torch.set_num_threads(1)
    start = time.perf_counter()
    record_shard(skill, shard, specs, library, teacher_actor, len(specs), 0, out)  # real episodes, all released
    return time.perf_counter() - start


def bench_shards(library: ReferenceLibrary, skill: str, n_shards: int = 4) -> dict:
    """Wall time of recording ``n_shards`` one-episode shards (simulation, rendering, MCAP, LeRobot) on one worker
    process and on two."""
    shards = shards_of(plan_episodes(library, n_shards, seed=0), 1)
    times = {}
    with tempfile.TemporaryDirectory(prefix="bench_shards_") as tmp:
        for workers in (1, 2):
            jobs = [(skill, library, specs, k, Path(tmp) / f"w{workers}" / f"shard{k}")
                    for k, specs in enumerate(shards)]
            with ProcessPoolExecutor(max_workers=workers) as pool:
                list(pool.map(_shard_job, [(skill, library, shards[0], 99, Path(tmp) / f"warm{workers}")]))
                start = time.perf_counter()
                list(pool.map(_shard_job, jobs))
                times[workers] = time.perf_counter() - start
    return {"skill": skill, "shards": n_shards, "one_worker_s": times[1], "two_workers_s": times[2],
            "speedup": times[1] / times[2]}
