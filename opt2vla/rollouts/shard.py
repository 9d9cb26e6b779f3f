"""One rollout shard on disk: its episodes recorded batch by batch into a LeRobot v3.0 dataset (``lerobot/``), one
MCAP log per episode (``mcap/``) and the episodes' metadata (``episodes.json``)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

from opt2vla.control.references import ReferenceLibrary
from opt2vla.control.rollout import Actor
from opt2vla.dataset.lerobot_writer import write_episodes
from opt2vla.dataset.mcap_log import write_episode_mcap
from opt2vla.robot import g1_constants as g1
from opt2vla.rollouts.recorder import EpisodeSpec, record_batch
from schemas.dataset import FrameLayout

LAYOUT = FrameLayout(g1.JOINT_NAMES, g1.ARM_JOINT_NAMES)


def batch_seed(seed: int, shard: int, first_episode: int) -> int:
    """The reset-noise seed of a batch: a function of the plan's seed and the batch's place in it."""
    return seed * 1_000_003 + shard * 1009 + first_episode


def mcap_name(skill: str, episode: int) -> str:
    return f"{skill}_{episode:06d}.mcap"


def record_shard(skill: str, shard: int, specs: list[EpisodeSpec], library: ReferenceLibrary,
                 act: Actor, simulations_per_batch: int, seed: int, out: Path,
                 metadata: dict | None = None) -> list[dict]:
    """Record ``specs`` into ``out`` (which must not hold a shard yet); returns the episodes' metadata rows."""
    summaries: list[dict] = []
    (out / "mcap").mkdir(parents=True)

    def episodes() -> Iterator[tuple[dict, str]]:
        for b in range(0, len(specs), simulations_per_batch):
            batch = specs[b: b + simulations_per_batch]
            for ep in record_batch(skill, library, act, batch, batch_seed(seed, shard, b), metadata=metadata):
                write_episode_mcap(out / "mcap" / mcap_name(skill, ep.spec.index), ep.control, ep.jpegs,
                                   {k: json.dumps(v) for k, v in ep.summary().items()})
                summaries.append(ep.summary())
                yield ep.frames, ep.prompt
            print(f"{skill} shard {shard}: {len(summaries)}/{len(specs)} episodes recorded")

    write_episodes(episodes(), out / "lerobot", f"opt2vla/{skill}-shard-{shard}", LAYOUT)
    (out / "episodes.json").write_text(json.dumps(summaries, indent=1))
    return summaries
