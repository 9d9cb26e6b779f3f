"""The teacher on the observed commands: on the reference's commands it acts as the teacher on the reference, on
other commands it follows them, and in the closed loop on the reference it passes the task gate."""

from __future__ import annotations

import numpy as np
import torch

from opt2vla.control.env import ForceTrackingEnv, in_base_frame
from opt2vla.control.force_tracking import EVALUATION_RANDOMIZATION
from opt2vla.control.observations import actor_columns
from opt2vla.control.rollout import teacher_actor
from opt2vla.evaluation.closed_loop import run_closed_loop
from opt2vla.evaluation.commanded_teacher import commanded_teacher_actor
from opt2vla.evaluation.protocol import score_episode
from opt2vla.sim.batched import CONTROL_DT_S
from schemas.control import ControlEnvConfig, Variant
from tests.evaluation.test_closed_loop import EPISODE, _library

COLUMNS = actor_columns(Variant.FCT)


def _env(library) -> ForceTrackingEnv:
    config = ControlEnvConfig(randomization=EVALUATION_RANDOMIZATION)
    return ForceTrackingEnv("box_pickup", library, Variant.FCT, 1, config, seed=0, n_workers=1,
                            trajectories=np.array([0]))


def _commanding(env: ForceTrackingEnv, t_s: float, force_n: float | None = None):
    """The env's observation with the reference's commands at ``t_s`` (the force replaced by ``force_n``)."""
    ref = env.library.sample(np.array([0]), np.array([t_s]))
    s = env.sim.sense()
    obs = env.get_observations().clone()
    local = in_base_frame(ref.ee_pos, s.base_pos, s.base_quat)
    obs["policy"][:, COLUMNS["ref_ee_pos"]] = torch.from_numpy(local).float()
    force = ref.contact_force_n if force_n is None else np.full((1, 2), force_n)
    obs["policy"][:, COLUMNS["ref_contact_force"]] = torch.from_numpy(force).float()
    return obs


def test_on_the_reference_commands_it_is_the_teacher_and_otherwise_follows_the_commands() -> None:
    library = _library("box_pickup")
    t_s = 3.0  # inside the grip: the force loop acts
    envs = [_env(library) for _ in range(3)]
    for env in envs:  # the same state, off the reset, in each copy
        for _ in range(round(t_s / CONTROL_DT_S)):
            env.step(torch.from_numpy(teacher_actor(env, env.get_observations())).float())
    assert envs[0].library.sample(np.array([0]), np.array([t_s])).hand_in_contact.all()
    reference = teacher_actor(envs[0], envs[0].get_observations())
    commanded = commanded_teacher_actor(envs[1], _commanding(envs[1], t_s + CONTROL_DT_S))
    np.testing.assert_allclose(commanded, reference, atol=1e-4)  # float32 observations
    squeezing = commanded_teacher_actor(envs[2], _commanding(envs[2], t_s + CONTROL_DT_S, force_n=40.0))
    changed = np.abs(squeezing - reference)[0] > 1e-3
    assert changed.any() and not changed[:12].any()  # a harder squeeze moves the arms only, not the legs


def test_the_oracle_through_the_commanded_teacher_passes_the_task_gate() -> None:
    [run] = run_closed_loop("wipe", _library("wipe"), commanded_teacher_actor, None, [EPISODE], seed=123)
    score = score_episode(run.trace)
    assert score.task and score.band and not run.trace.terminated_early
