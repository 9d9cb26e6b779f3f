"""The closed loop's rates and hand-over, and the oracle (reference commands, the privileged teacher as the
controller) passing each skill's task gate through the scoring protocol."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from opt2vla.control.observations import actor_columns
from opt2vla.control.references import ReferenceLibrary
from opt2vla.control.rollout import teacher_actor
from opt2vla.dataset.mcap_log import TARGETS_EVERY, read_topics, write_episode_mcap
from opt2vla.evaluation.closed_loop import (
    COMMANDS_PER_INFERENCE,
    CONTROL_STEPS_PER_COMMAND,
    INITIALIZATION_S,
    LEAD_COMMANDS,
    ClosedLoopEpisode,
    run_closed_loop,
)
from opt2vla.evaluation.closed_loop_report import plot_palm_errors, plot_tracking_diagnostics
from opt2vla.evaluation.protocol import score_episode
from opt2vla.evaluation.score import palm_error_series, palm_force_series
from opt2vla.sim.batched import CONTROL_DT_S
from opt2vla.trajopt.library import Case, solve_group, tables
from opt2vla.vla.configuration_opt2vla import Opt2VlaConfig
from opt2vla.vla.modeling_opt2vla import Opt2VlaPolicy
from schemas.control import Variant
from schemas.skills import BoxPickupParams, ShelfPushParams, WipeParams
from schemas.trajopt import TrajOptConfig
from tests.cases import short_s

CASES = {"wipe": Case("wipe", WipeParams(), 10.0, duration_s=7.2),  # two double strokes (one is short of 5 cm
         # after the unscored first 1.8 s at some frictions)
         "shelf_push": Case("shelf_push", ShelfPushParams(), 10.0, duration_s=short_s("shelf_push")),
         "box_pickup": Case("box_pickup", BoxPickupParams(box_mass_kg=1.0), 10.0, duration_s=short_s("box_pickup"))}


def _library(skill: str) -> ReferenceLibrary:
    knots, _ = tables(solve_group([CASES[skill]], TrajOptConfig()))
    return ReferenceLibrary(knots)


EPISODE = ClosedLoopEpisode(trajectory=0, appearance=1, prompt="Wipe the table with firm pressure.", band="firm")


@pytest.mark.parametrize("skill", sorted(CASES))
def test_the_oracle_with_the_teacher_passes_each_task_gate(skill: str) -> None:
    [run] = run_closed_loop(skill, _library(skill), teacher_actor, None, [EPISODE], seed=123)
    trace = run.trace
    score = score_episode(trace)
    assert score.task and not trace.terminated_early
    assert score.windows and score.band  # the reference's 10 N is inside the firm band


class _CountingPlanner:
    """A real (untrained) planner whose calls and chunks are kept."""

    def __init__(self) -> None:
        torch.manual_seed(0)
        self.policy = Opt2VlaPolicy(Opt2VlaConfig(variant="C7", device="cpu", width=32, heads=2, dit_layers=2))
        self.policy.eval()
        self.batches: list[dict] = []
        self.chunks: list[torch.Tensor] = []

    def __call__(self, batch: dict) -> torch.Tensor:
        self.batches.append(batch)
        chunk = self.policy.predict_action_chunk(batch)
        chunk[..., 12:] = 7.0 + len(self.chunks)  # a recognizable force per inference
        self.chunks.append(chunk)
        return chunk


def test_commands_switch_to_the_planner_after_the_initialization_at_5_and_50_hz(tmp_path) -> None:
    library = _library("wipe")
    planner = _CountingPlanner()
    seen_motion = []

    def controller(env, obs):  # the teacher, keeping the target motion the controller is shown
        seen_motion.append(obs["policy"][0, actor_columns(Variant.FCT)["ref_ee_motion"]].double().numpy())
        return teacher_actor(env, obs)

    [run] = run_closed_loop("wipe", library, controller, planner, [EPISODE], seed=123, log=True)
    trace = run.trace
    steps = len(trace.issued_force_n)
    duration = library.duration_s(np.array([0]))[0]
    assert steps == int(np.ceil(duration / CONTROL_DT_S)) - round(INITIALIZATION_S / CONTROL_DT_S)
    per_inference = CONTROL_STEPS_PER_COMMAND * COMMANDS_PER_INFERENCE  # 40 control steps = 200 ms
    assert len(planner.batches) == int(np.ceil(steps / per_inference))
    for i in range(len(planner.chunks)):  # every control step of inference i issues that chunk's force
        np.testing.assert_allclose(trace.issued_force_n[i * per_inference:(i + 1) * per_inference], 7.0 + i)
    start = round(INITIALIZATION_S / CONTROL_DT_S)
    step = start + per_inference + 3 * CONTROL_STEPS_PER_COMMAND  # the second chunk's fourth command
    chunk = planner.chunks[1][0, :, :12].double().numpy()
    ahead = np.concatenate([chunk[3 + lead] - chunk[3] for lead in LEAD_COMMANDS])
    np.testing.assert_allclose(seen_motion[step], ahead, atol=1e-5)  # the target's motion ahead, from the chunk
    batch = planner.batches[1]
    assert batch["observation.state"].shape == (1, 10, 78) and batch["observation.images.chest"].shape == (
        1, 3, 240, 320)
    assert batch["observation.images.chest"].dtype == torch.uint8 and batch["task"] == [EPISODE.prompt]
    history = planner.batches[0]["observation.state"][0]
    assert not torch.equal(history[-1], history[0])  # 1.8 s of states: the history is filled

    # the log holds the initialization too, with what was issued
    np.testing.assert_allclose(run.log.force_ref[start:], trace.issued_force_n)
    np.testing.assert_allclose(run.log.palm_force[start:], trace.measured_force_n)
    assert len(run.camera) == len(planner.batches) and run.camera[0].t_s == pytest.approx(INITIALIZATION_S)
    reference_ee = library.sample(np.array([0]), np.array([0.5]))  # the initialization follows the reference
    np.testing.assert_allclose(run.log.ee_target[99], reference_ee.ee_pos[0], atol=1e-3)
    path = write_episode_mcap(tmp_path / "episode.mcap", run.log, run.camera, {"row": "test"})
    topics = read_topics(path)
    assert topics["/command"] == steps + start and topics["/camera/chest"] == len(run.camera)
    t_s, measured, issued, _ = palm_force_series(path)
    np.testing.assert_allclose(issued[start:], trace.issued_force_n, atol=1e-5)  # what the diagnostics plot reads
    assert plot_tracking_diagnostics({"wipe": {"firm": path}}, "test", INITIALIZATION_S, tmp_path / "d.png").is_file()
    t_s, palm_error = palm_error_series(path)  # rotated into the reset heading: the norms are the log's
    logged = (run.log.ee_pos[:, :2] - run.log.ee_target[:, :2])[::TARGETS_EVERY]  # /tf goes out at 50 Hz
    np.testing.assert_allclose(np.linalg.norm(palm_error, axis=-1), np.linalg.norm(logged, axis=-1), atol=1e-6)
    assert plot_palm_errors({"wipe": {"firm": path}}, "test", INITIALIZATION_S, tmp_path / "e.png").is_file()
