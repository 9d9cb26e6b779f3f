"""Success-gated recording: a failed slot is retried with a new seed and another trajectory of its band, only
successful episodes are written, and a slot stops at its bound of attempts."""

import json

import numpy as np
import torch

from opt2vla.control.rollout import teacher_actor
from opt2vla.rollouts.plan import retry
from opt2vla.rollouts.recorder import EpisodeSpec
from opt2vla.rollouts.shard import record_shard
from schemas.dataset import band_of


def test_a_retry_keeps_the_slot_band_and_appearance_and_is_a_function_of_the_seed(library):
    spec = EpisodeSpec(index=3, trajectory=0, appearance=2)
    again = retry(library, spec, 1, seed=5)
    assert again == retry(library, spec, 1, seed=5) and again.attempt == 1 and again.index == 3
    assert again.appearance == 2
    assert band_of(library.target_force_n[again.trajectory]) == band_of(library.target_force_n[0])


def test_a_failed_slot_is_retried_until_it_succeeds_and_only_successes_are_written(library, tmp_path):
    """The first batch stands still (zero actions: nothing lifted), every later one is the teacher."""
    first_env: list[int] = []

    def stand_then_teach(env, obs):
        first_env[:] = first_env or [id(env)]
        return torch.zeros(env.num_envs, 29) if id(env) == first_env[0] else teacher_actor(env, obs)

    specs = [EpisodeSpec(index=0, trajectory=0, appearance=1), EpisodeSpec(index=1, trajectory=1, appearance=3)]
    episodes, attempts = record_shard("box_pickup", 0, specs, library, stand_then_teach, 2, seed=0,
                                      out=tmp_path / "shard", max_attempts=3)
    assert [(a["episode"], a["attempt"], a["success"]) for a in attempts] == [
        (0, 0, False), (1, 0, False), (0, 1, True), (1, 1, True)]
    assert [e["episode"] for e in episodes] == [0, 1] and all(e["attempt"] == 1 and e["success"] for e in episodes)
    assert json.loads((tmp_path / "shard" / "attempts.json").read_text()) == attempts
    assert sorted(p.name for p in (tmp_path / "shard" / "mcap").iterdir()) == [
        "box_pickup_000000.mcap", "box_pickup_000001.mcap"]
    assert np.all([a["band"] == "firm" for a in attempts if a["episode"] == 0])


def test_a_slot_that_keeps_failing_stops_at_its_bound_and_writes_nothing(library, tmp_path):
    spec = EpisodeSpec(index=0, trajectory=0, appearance=0)
    episodes, attempts = record_shard("box_pickup", 0, [spec], library, lambda env, obs: torch.zeros(1, 29), 1,
                                      seed=0, out=tmp_path / "shard", max_attempts=2)
    assert episodes == [] and [(a["attempt"], a["success"]) for a in attempts] == [(0, False), (1, False)]
    assert list((tmp_path / "shard" / "mcap").iterdir()) == []
