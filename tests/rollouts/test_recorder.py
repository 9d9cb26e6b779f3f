"""The episode plan and the recorder: balanced bands, deterministic plans, and recorded episodes whose frames,
control log and metadata agree with the simulation."""

import numpy as np
import torch

from opt2vla.dataset.camera_stream import decode_h264
from opt2vla.dataset.mcap_log import read_topics, write_episode_mcap
from opt2vla.rollouts.plan import plan_episodes, shards_of
from opt2vla.rollouts.recorder import CONTROL_STEPS_PER_FRAME, EpisodeSpec, record_batch
from schemas.dataset import CAMERA_SHAPE, band_of


def test_the_plan_alternates_the_bands_present_and_is_a_function_of_its_seed(library):
    """The fixture library holds 8 N (firm) and 14 N (strong): episodes alternate between them."""
    plan = plan_episodes(library, 6, seed=3)
    assert [band_of(library.target_force_n[e.trajectory]) for e in plan] == ["firm", "strong"] * 3
    assert plan == plan_episodes(library, 6, seed=3) and plan != plan_episodes(library, 6, seed=4)
    assert [len(s) for s in shards_of(plan, 4)] == [4, 2]


def test_a_recorded_batch_holds_consistent_frames_logs_and_metadata(library, tmp_path):
    """A zero policy goes to the default pose: the robot stands, never grips, and every stream has its rate."""
    specs = [EpisodeSpec(index=0, trajectory=0, appearance=1), EpisodeSpec(index=1, trajectory=1, appearance=4)]
    episodes = record_batch("box_pickup", library, lambda env, obs: torch.zeros(len(obs), 29), specs, seed=0)
    for ep, spec in zip(episodes, specs, strict=True):
        n_steps = len(ep.control.t_s)
        n_frames = len(ep.frames["image"])
        assert n_frames == len(ep.camera) == (n_steps - 1) // CONTROL_STEPS_PER_FRAME + 1
        assert [f.t_s for f in ep.camera] == list(ep.control.t_s[::CONTROL_STEPS_PER_FRAME])
        assert ep.frames["image"].shape[1:] == CAMERA_SHAPE and ep.frames["image"].dtype == np.uint8
        assert ep.frames["observation.state"].shape == (n_frames, 78) and ep.frames["action"].shape == (n_frames, 14)
        np.testing.assert_allclose(ep.frames["action"][:, 12:], ep.control.force_ref[::CONTROL_STEPS_PER_FRAME])
        np.testing.assert_allclose(ep.frames["observation.state"][:, :29],
                                   ep.control.joint_pos[::CONTROL_STEPS_PER_FRAME])
        assert ep.target_force_n == library.target_force_n[spec.trajectory] and not ep.fell and not ep.success
        # never grips: an arm swinging from the reference's first pose to the default may brush the box (seed 0:
        # 2.4 N on the 8 N trajectory), far from the commanded squeeze
        assert ep.measured_force_n < 0.5 * ep.target_force_n
        summary = ep.summary()
        assert summary["appearance"] == spec.appearance and summary["prompt"] == ep.prompt
        assert summary["prompt"] == ("Pick up the box firmly." if spec.trajectory == 0 else
                                     "Pick up the box strongly.")
    assert not np.array_equal(episodes[0].frames["image"][0], episodes[1].frames["image"][0])  # appearances differ
    path = write_episode_mcap(tmp_path / "e.mcap", episodes[0].control, episodes[0].camera, {"skill": "box_pickup"})
    topics = read_topics(path)
    assert topics["/joint_states"] == len(episodes[0].control.t_s)
    assert topics["/camera/chest"] == len(episodes[0].camera)
    decoded = decode_h264(episodes[0].camera)  # the MCAP's video is the dataset's frames
    assert len(decoded) == len(episodes[0].frames["image"])
    assert np.abs(decoded[-1].astype(int) - episodes[0].frames["image"][-1].astype(int)).mean() < 8


def test_recorded_wipes_carry_the_table_friction_they_were_simulated_with():
    """Each wiping episode draws its pad-table friction from the randomization's range; the simulated tabletop
    has it and the episode's metadata records it."""
    from opt2vla.control.references import ReferenceLibrary
    from opt2vla.control.rollout import teacher_actor
    from opt2vla.trajopt.library import Case, solve_group, tables
    from schemas.control import Randomization
    from schemas.skills import WipeParams
    from schemas.trajopt import TrajOptConfig
    from tests.cases import short_s

    knots, _ = tables(solve_group([Case("wipe", WipeParams(), 10.0, duration_s=short_s("wipe"))], TrajOptConfig()))
    library = ReferenceLibrary(knots)
    specs = [EpisodeSpec(index=i, trajectory=0, appearance=i) for i in range(2)]
    episodes = record_batch("wipe", library, teacher_actor, specs, seed=0)
    low, high = Randomization().table_friction
    mus = [ep.summary()["table_friction"] for ep in episodes]
    assert all(low <= mu <= high for mu in mus) and mus[0] != mus[1]
    assert library.scenes[0]["table_friction"] == (low + high) / 2  # the plan's drag: the range's middle
    assert all(ep.scene["table_friction"] == mu for ep, mu in zip(episodes, mus, strict=True))
