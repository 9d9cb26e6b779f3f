"""A release assembled from recorded shards: the episodes of every shard renumbered in order, each MCAP named by its
release index and labelled with it, LeRobot and the GR00T export holding the same episodes, the yield counting
every attempt; no successful episode is an error that names the yield. A slot whose retry succeeds after a later
slot keeps one episode order in every format, and the cross-check names a swapped MCAP."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch

from opt2vla.control.rollout import teacher_actor
from opt2vla.dataset.cross_check import cross_check_release
from opt2vla.dataset.lerobot_writer import load
from opt2vla.dataset.mcap_metadata import read_episode_metadata
from opt2vla.dataset.release import Shard, assemble_release
from opt2vla.rollouts.recorder import EpisodeSpec
from opt2vla.rollouts.shard import record_shard

PROVENANCE = {"code_version": "0+test", "preset": "smoke", "seed": 0, "digests": {}}


def _still(env, obs):
    return torch.zeros(env.num_envs, 29)


def _stand_first_then_teach():
    """An actor that stands still in the first batch it sees (its episode fails) and is the teacher afterwards."""
    first_env: list[int] = []

    def act(env, obs):
        first_env[:] = first_env or [id(env)]
        return _still(env, obs) if id(env) == first_env[0] else teacher_actor(env, obs)

    return act


@pytest.fixture(scope="module")
def shards(library, tmp_path_factory) -> list[Shard]:
    """A shard whose first slot fails (it stands still), its second succeeds, then the first slot's retry succeeds
    (recording order, slot 1 then slot 0, differs from slot order), and one whose only slot stands still until it
    is out of attempts."""
    root = tmp_path_factory.mktemp("shards")
    specs = [EpisodeSpec(index=0, trajectory=0, appearance=1), EpisodeSpec(index=1, trajectory=1, appearance=3)]
    record_shard("box_pickup", 0, specs, library, _stand_first_then_teach(), 1, seed=0, out=root / "retried",
                 max_attempts=2)
    record_shard("box_pickup", 1, specs[:1], library, _still, 1, seed=0, out=root / "still", max_attempts=2)
    return [Shard("box_pickup", "a" * 64, root / "retried"), Shard("box_pickup", "b" * 64, root / "still")]


@pytest.fixture(scope="module")
def release(shards, tmp_path_factory) -> tuple[Path, dict]:
    root = tmp_path_factory.mktemp("release")
    out = root / "release"
    out.mkdir()
    (root / "library.parquet").write_bytes(b"PAR1")
    summary = assemble_release(shards, out, "g1-test", PROVENANCE, {"box_pickup_to_library.parquet":
                                                                   root / "library.parquet"}, "licence",
                               root / "validation")
    return out, summary


def test_a_release_renumbers_the_shards_episodes_and_counts_every_attempt(release) -> None:
    out, summary = release
    assert summary["episodes"] == 2 and summary["success_rate"] == 1.0 and summary["yield"] == {"box_pickup": 0.4}
    episodes = [json.loads(line) for line in (out / "meta" / "episodes.jsonl").read_text().splitlines()]
    assert [(e["episode_index"], e["episode"], e["attempt"], e["shard"]) for e in episodes] == [
        (0, 1, 0, "a" * 64), (1, 0, 1, "a" * 64)]
    assert sorted(p.name for p in (out / "mcap").iterdir()) == ["episode_000000.mcap", "episode_000001.mcap"]
    labels = read_episode_metadata(out / "mcap" / "episode_000001.mcap")
    assert (labels["episode_index"], labels["skill_episode_index"], labels["shard"]) == (1, 0, "a" * 64)
    assert load(out / "lerobot", "opt2vla/g1-test").meta.total_episodes == 2
    assert json.loads((out / "provenance" / "provenance.json").read_text())["gr00t_validation"]["frames"] == \
        summary["frames"]
    assert (out / "provenance" / "box_pickup_to_library.parquet").read_bytes() == b"PAR1"
    assert 'Prompts: "Pick up the box firmly."' in (out / "README.md").read_text()


def test_a_retried_slot_keeps_one_episode_order_in_every_format(release) -> None:
    out, _ = release
    episodes = [json.loads(line) for line in (out / "meta/episodes.jsonl").read_text().splitlines()]
    lerobot = load(out / "lerobot", "opt2vla/g1-test")
    for e in episodes:
        frames = lerobot.hf_dataset.filter(lambda row, i=e["episode_index"]: row["episode_index"] == i)
        assert len(frames) == e["frames"]
        assert float(frames[0]["target_force_n"]) == pytest.approx(e["target_force_n"], abs=1e-4)
    assert cross_check_release(out) == []


def test_the_cross_check_names_the_episode_and_field_of_a_swapped_mcap(release, tmp_path) -> None:
    swapped = tmp_path / "swapped"
    shutil.copytree(release[0], swapped)
    first, second = (swapped / "mcap" / f"episode_{i:06d}.mcap" for i in (0, 1))
    first.rename(tmp_path / "tmp.mcap")
    second.rename(first)
    (tmp_path / "tmp.mcap").rename(second)
    problems = cross_check_release(swapped)
    assert any(p.startswith("episode 0: mcap target_force_n") for p in problems), problems
    assert any(p.startswith("episode 1: palm_force differs between lerobot and mcap") for p in problems), problems
    shutil.rmtree(swapped / "mcap")
    assert cross_check_release(swapped) == []  # a pull without MCAP: the other formats still agree


def test_no_successful_episode_is_an_error_that_names_the_yield(shards, tmp_path: Path):
    with pytest.raises(ValueError, match="ran out of attempts.*'yield': 0.0"):
        assemble_release(shards[1:], tmp_path, "g1-test", PROVENANCE, {}, "licence", tmp_path / "validation")
    assert list(tmp_path.iterdir()) == []
