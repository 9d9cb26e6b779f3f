"""One rollout shard on disk: its successful episodes recorded batch by batch into a LeRobot v3.0 dataset
(``lerobot/``), one MCAP log per episode (``mcap/``), the episodes' metadata (``episodes.json``) and every attempt
(``attempts.json``)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

from opt2vla.control.references import ReferenceLibrary
from opt2vla.control.rollout import Actor
from opt2vla.dataset.lerobot_writer import G1_LAYOUT, write_episodes
from opt2vla.dataset.mcap_log import shard_log_name, write_episode_mcap
from opt2vla.rollouts.plan import retry
from opt2vla.rollouts.recorder import EpisodeSpec, record_batch
from schemas.dataset import CameraFormat

ATTEMPT_FIELDS = ("episode", "attempt", "band", "target_force_n", "trajectory", "success", "fell", "force_mae_n")


def batch_seed(seed: int, shard: int, first_episode: int, attempt: int = 0) -> int:
    """The reset-noise seed of a batch: a function of the plan's seed, the batch's place in it and the attempt."""
    return seed * 1_000_003 + shard * 1009 + first_episode + attempt * 100_003


def record_shard(skill: str, shard: int, specs: list[EpisodeSpec], library: ReferenceLibrary, act: Actor,
                 simulations_per_batch: int, seed: int, out: Path, max_attempts: int = 1,
                 metadata: dict | None = None, camera_format: CameraFormat = "h264") -> tuple[list[dict], list[dict]]:
    """Record ``specs`` into ``out`` (which must not hold a shard yet), success-gated: each slot is attempted until
    an episode succeeds, at most ``max_attempts`` times (``plan.retry``: a new seed and another trajectory of the
    band). Only successful episodes are written. Returns the written episodes' metadata rows, in the order their
    frames were written to ``lerobot/`` (recording order: a slot whose retry succeeded comes after the slots that
    succeeded first), and one row per attempt (``attempts.json``; a slot whose last attempt failed is out of
    attempts).

    ``episodes.json`` keeps that recording order, so the i-th row describes LeRobot's episode i; the release
    renumbers rows in this order and names every MCAP after it (``dataset.release``). Writing in slot order instead
    would hold every retried episode's frames in memory until the slots before it succeed."""
    summaries: list[dict] = []
    attempts: list[dict] = []
    (out / "mcap").mkdir(parents=True)

    def episodes() -> Iterator[tuple[dict, str]]:
        pending = list(specs)
        for attempt in range(max_attempts):
            tried = pending if attempt == 0 else [retry(library, spec, attempt, seed) for spec in pending]
            pending = []
            for b in range(0, len(tried), simulations_per_batch):
                batch = tried[b: b + simulations_per_batch]
                for ep in record_batch(skill, library, act, batch, batch_seed(seed, shard, b, attempt),
                                       metadata=metadata, camera_format=camera_format):
                    attempts.append({k: ep.summary()[k] for k in ATTEMPT_FIELDS})
                    if not ep.success:
                        pending.append(ep.spec)
                        continue
                    write_episode_mcap(out / "mcap" / shard_log_name(skill, ep.spec.index), ep.control, ep.camera,
                                       ep.summary())
                    summaries.append(ep.summary())
                    yield ep.frames, ep.prompt
            print(f"{skill} shard {shard}: attempt {attempt + 1}/{max_attempts}, {len(summaries)}/{len(specs)} "
                  f"episodes succeeded")
            if not pending:
                break

    write_episodes(episodes(), out / "lerobot", f"opt2vla/{skill}-shard-{shard}", G1_LAYOUT)
    (out / "episodes.json").write_text(json.dumps(summaries, indent=1))
    (out / "attempts.json").write_text(json.dumps(attempts, indent=1))
    return summaries, attempts
