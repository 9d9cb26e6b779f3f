"""A release assembled from recorded shards: the episodes of every shard renumbered in order, each MCAP named by its
release index and labelled with it, LeRobot and the GR00T export holding the same episodes, the yield counting
every attempt; no successful episode is an error that names the yield."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from opt2vla.control.rollout import teacher_actor
from opt2vla.dataset.lerobot_writer import load
from opt2vla.dataset.mcap_metadata import read_episode_metadata
from opt2vla.dataset.release import Shard, assemble_release
from opt2vla.rollouts.recorder import EpisodeSpec
from opt2vla.rollouts.shard import record_shard

PROVENANCE = {"code_version": "0+test", "preset": "smoke", "seed": 0, "digests": {}}


def _still(env, obs):
    return torch.zeros(env.num_envs, 29)


@pytest.fixture(scope="module")
def shards(library, tmp_path_factory) -> list[Shard]:
    """A shard of two teacher episodes and one whose only slot stands still until it is out of attempts."""
    root = tmp_path_factory.mktemp("shards")
    specs = [EpisodeSpec(index=0, trajectory=0, appearance=1), EpisodeSpec(index=1, trajectory=1, appearance=3)]
    record_shard("box_pickup", 0, specs, library, teacher_actor, 2, seed=0, out=root / "taught")
    record_shard("box_pickup", 1, specs[:1], library, _still, 1, seed=0, out=root / "still", max_attempts=2)
    return [Shard("box_pickup", "a" * 64, root / "taught"), Shard("box_pickup", "b" * 64, root / "still")]


def test_a_release_renumbers_the_shards_episodes_and_counts_every_attempt(shards, tmp_path: Path):
    out = tmp_path / "release"
    out.mkdir()
    (tmp_path / "library.parquet").write_bytes(b"PAR1")
    summary = assemble_release(shards, out, "g1-test", PROVENANCE, {"box_pickup_to_library.parquet":
                                                                   tmp_path / "library.parquet"}, "licence",
                               tmp_path / "validation")
    assert summary["episodes"] == 2 and summary["success_rate"] == 1.0 and summary["yield"] == {"box_pickup": 0.5}
    episodes = [json.loads(line) for line in (out / "meta" / "episodes.jsonl").read_text().splitlines()]
    assert [(e["episode_index"], e["episode"], e["shard"]) for e in episodes] == [(0, 0, "a" * 64), (1, 1, "a" * 64)]
    assert sorted(p.name for p in (out / "mcap").iterdir()) == ["episode_000000.mcap", "episode_000001.mcap"]
    labels = read_episode_metadata(out / "mcap" / "episode_000001.mcap")
    assert (labels["episode_index"], labels["skill_episode_index"], labels["shard"]) == (1, 1, "a" * 64)
    assert load(out / "lerobot", "opt2vla/g1-test").meta.total_episodes == 2
    assert json.loads((out / "provenance" / "provenance.json").read_text())["gr00t_validation"]["frames"] == \
        summary["frames"]
    assert (out / "provenance" / "box_pickup_to_library.parquet").read_bytes() == b"PAR1"
    assert 'Prompts: "Pick up the box firmly."' in (out / "README.md").read_text()


def test_no_successful_episode_is_an_error_that_names_the_yield(shards, tmp_path: Path):
    with pytest.raises(ValueError, match="ran out of attempts.*'yield': 0.0"):
        assemble_release(shards[1:], tmp_path, "g1-test", PROVENANCE, {}, "licence", tmp_path / "validation")
    assert list(tmp_path.iterdir()) == []
