"""The closed loop of the appendix's "Execution and observations": VLA planner -> FCT controller -> physics.

Rates: VLA inference at 5 Hz (a 16-step chunk, of which the 10 commands up to the next inference are issued), issued
commands at 50 Hz (each held for 4 control steps), the FCT controller at 200 Hz, physics at 1 kHz with the PD inside.
The chest camera is rendered when the planner needs a frame. For the first 1.8 s the controller follows the
reference commands (the initialization, not scored); then the planner's commands replace the reference in the
controller's observation (end-effector targets in the base frame and palm force references: what the release's
``action`` holds). An episode ends at its horizon or on a fall; the trace from the start of VLA control is what the
scoring protocol reads. Without a planner the loop is the ``oracle``: the reference commands throughout, through the
same protocol (the hierarchy's upper bound).

The environment is the controllers' own :class:`ForceTrackingEnv` under the evaluation protocol's reset noise; its
lost-reference termination is switched off (the reference is not the command any more) and its library's durations
are extended to the horizon (the reference holds its last knot beyond its end).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from tensordict import TensorDict

from opt2vla.control.env import ForceTrackingEnv
from opt2vla.control.force_tracking import EVALUATION_RANDOMIZATION
from opt2vla.control.observations import LEAD_TIMES_S, actor_columns
from opt2vla.control.references import ReferenceLibrary, ReferenceSample
from opt2vla.control.rollout import Actor, run_first_episodes
from opt2vla.dataset.camera_stream import CameraEncoder, CameraFrame
from opt2vla.dataset.mcap_log import ControlLog
from opt2vla.evaluation.protocol import EpisodeTrace
from opt2vla.geometry import quat_to_matrix
from opt2vla.rollouts.recorder import (
    SimulationViews,
    control_log,
    log_row,
    robot_body_ids,
    state_vector,
)
from opt2vla.sim.batched import CONTROL_DT_S, Sensing
from opt2vla.sim.render import CameraRenderer
from opt2vla.skills import get_skill
from opt2vla.vla.samples import STATE_KEY
from schemas.control import ControlEnvConfig, Randomization, Variant
from schemas.dataset import CAMERA_KEY, DATASET_FPS
from schemas.vla import CHUNK, HISTORY_SPACING_FRAMES

INITIALIZATION_S = 1.8
CONTROL_STEPS_PER_COMMAND = round(1.0 / (DATASET_FPS * CONTROL_DT_S))  # 4: commands at 50 Hz
COMMANDS_PER_INFERENCE = 10  # 5 Hz inference
HISTORY = 10
Planner = Callable[[dict], torch.Tensor]
"""A batch (``observation.state`` (B, 10, 78) raw history at 200 ms spacing, the chest image (B, 3, 240, 320) uint8,
``task`` prompts) -> a chunk (B, 16, 14) of actions in the release's units (``Opt2VlaPolicy.predict_action_chunk``)."""


def protocol_randomization(skill: str) -> Randomization:
    """The appendix's resets, everything else off: 0.03 rad on the arm and leg joints' positions (shelf: arms only,
    its legs at the prescribed posture), velocities perturbed on every joint and the base."""
    return EVALUATION_RANDOMIZATION.model_copy(
        update={"reset_noise_joints": "arms" if skill == "shelf_push" else "arms_and_legs"})


@dataclass(frozen=True)
class ClosedLoopRun:
    """One episode's scored trace and, when logging, its 200 Hz log from the start (the initialization included)
    with the issued commands as ``ee_target`` / ``force_ref`` and the planner's camera frames (5 Hz)."""

    trace: EpisodeTrace
    log: ControlLog | None = None
    camera: list[CameraFrame] = field(default_factory=list)


@dataclass(frozen=True)
class ClosedLoopEpisode:
    """One evaluation episode: a library trajectory (the scene's placement and reset, and the reference commands
    of the initialization and the oracle), the appearance, and the prompt."""

    trajectory: int
    appearance: int
    prompt: str
    band: str


class HorizonLibrary(ReferenceLibrary):
    """A reference library whose trajectories last ``extra_s`` longer (their last knot held), so an episode can run
    to the evaluation horizon."""

    def __init__(self, library: ReferenceLibrary, extra_s: float):
        self.__dict__.update(library.__dict__)
        self.extra_s = extra_s

    def duration_s(self, index: np.ndarray) -> np.ndarray:
        return super().duration_s(index) + self.extra_s


def _command_columns(variant: Variant) -> tuple[slice, slice, slice]:
    """Where ``ref_ee_pos`` (12), ``ref_ee_motion`` (12 x leads) and ``ref_contact_force`` (2) sit in the actor's
    observation."""
    columns = actor_columns(variant)
    return columns["ref_ee_pos"], columns["ref_ee_motion"], columns["ref_contact_force"]


LEAD_COMMANDS = tuple(round(lead / (CONTROL_STEPS_PER_COMMAND * CONTROL_DT_S)) for lead in LEAD_TIMES_S)
"""``ref_ee_motion``'s lead times in the chunk's commands (2, 4, 6): the chunk always holds them (an inference
every 10 of its 16 commands)."""
assert COMMANDS_PER_INFERENCE - 1 + max(LEAD_COMMANDS) < CHUNK, "the chunk must hold the motion ahead of its commands"


class _ClosedLoop:
    """The actor and step hook of :func:`run_first_episodes` for one batch of episodes."""

    def __init__(self, env: ForceTrackingEnv, controller: Actor, planner: Planner | None, prompts: list[str],
                 log: bool):
        self.env, self.controller, self.planner, self.prompts = env, controller, planner, prompts
        self.ee_cols, self.motion_cols, self.force_cols = _command_columns(env.variant)
        self.step = 0
        self.start_step = math.ceil(INITIALIZATION_S / CONTROL_DT_S - 1e-9)
        self.states: list[np.ndarray] = []  # 50 Hz, (N, 78) each
        self.issued: list[np.ndarray] = []  # per control step, (N, 2)
        self.chunk: np.ndarray | None = None
        self.command = np.zeros((env.num_envs, 14))
        self.motion = np.zeros((env.num_envs, self.motion_cols.stop - self.motion_cols.start))
        self.command_base = np.tile([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], (env.num_envs, 1))
        self.views = SimulationViews(env.sim) if planner is not None or log else None
        self.camera = CameraRenderer(env.sim.model) if planner is not None else None
        self.log = log
        self.bodies = robot_body_ids(env.sim.model)
        self.rows: list[dict[str, list]] = [{} for _ in range(env.num_envs)]
        inference_hz = 1.0 / (COMMANDS_PER_INFERENCE * CONTROL_STEPS_PER_COMMAND * CONTROL_DT_S)
        self.encoders = [CameraEncoder(inference_hz) for _ in range(env.num_envs)]

    def close(self) -> None:
        if self.camera is not None:
            self.camera.close()

    def _history(self) -> torch.Tensor:
        """The last 10 states at 200 ms spacing, oldest first, the first state repeated where there is none."""
        k = len(self.states) - 1
        rows = [max(0, k - HISTORY_SPACING_FRAMES * i) for i in range(HISTORY - 1, -1, -1)]
        return torch.from_numpy(np.stack([self.states[r] for r in rows], 1)).float()

    def _images(self) -> torch.Tensor:
        frames = []
        for e in range(self.env.num_envs):
            model, data = self.views(e)
            image = self.camera.render(data, model).copy()
            if self.log:
                self.encoders[e].add(self.step * CONTROL_DT_S, image)
            frames.append(torch.from_numpy(image).permute(2, 0, 1))
        return torch.stack(frames)

    def act(self, env: ForceTrackingEnv, obs: TensorDict) -> torch.Tensor:
        policy_obs = obs["policy"].clone()
        self.command_base = env.sim.qpos()[:, :7].copy()  # the base frame the commands are read in (now)
        vla_step = self.step - self.start_step
        if self.planner is None or vla_step < 0:  # the reference commands, as the observation holds them
            self.command = torch.cat([policy_obs[:, self.ee_cols], policy_obs[:, self.force_cols]], 1).numpy()
        elif vla_step % CONTROL_STEPS_PER_COMMAND == 0:
            k = vla_step // CONTROL_STEPS_PER_COMMAND
            if k % COMMANDS_PER_INFERENCE == 0:
                batch = {STATE_KEY: self._history(), CAMERA_KEY: self._images(), "task": self.prompts}
                self.chunk = np.asarray(self.planner(batch), dtype=float)
            i = k % COMMANDS_PER_INFERENCE
            self.command = self.chunk[:, i]
            self.motion = np.concatenate([self.chunk[:, i + lead, :12] - self.command[:, :12]
                                          for lead in LEAD_COMMANDS], 1)
        if self.planner is not None and vla_step >= 0:
            policy_obs[:, self.ee_cols] = torch.from_numpy(self.command[:, :12]).float()
            policy_obs[:, self.motion_cols] = torch.from_numpy(self.motion).float()
            policy_obs[:, self.force_cols] = torch.from_numpy(self.command[:, 12:]).float()
        self.issued.append(self.command[:, 12:].copy())
        self.step += 1
        commanded = obs.clone()
        commanded["policy"] = policy_obs
        return self.controller(env, commanded)

    def after_step(self, step: int, s: Sensing, ref: ReferenceSample, alive: np.ndarray) -> None:
        if step % CONTROL_STEPS_PER_COMMAND == 0:
            self.states.append(state_vector(s))
        if self.log and step > 0:
            self._log(step, s, alive)

    def _log(self, step: int, s: Sensing, alive: np.ndarray) -> None:
        """The release's log row of every live simulation, with the command executed during this step (its
        end-effector targets in the world through the base pose they were read at, before the step)."""
        local = self.command[:, :12].reshape(-1, 4, 3)
        base_pos, base_quat = self.command_base[:, :3], self.command_base[:, 3:7]
        target = np.einsum("nij,nkj->nki", quat_to_matrix(base_quat), local) + base_pos[:, None, :]
        for e in np.flatnonzero(alive):
            _, data = self.views(int(e))
            row = log_row(s, int(e), data, self.bodies, step * CONTROL_DT_S, target[e], self.command[e, 12:])
            for key, value in row.items():
                self.rows[e].setdefault(key, []).append(value)


def run_closed_loop(skill: str, library: ReferenceLibrary, controller: Actor, planner: Planner | None,
                    episodes: list[ClosedLoopEpisode], seed: int, log: bool = False) -> list[ClosedLoopRun]:
    """Run ``episodes`` as one batch (one simulation each) with ``controller`` (the FCT student's
    :func:`policy_actor`; the oracle may also use the privileged teacher) reading the issued commands in its
    ``policy`` observation, and return each one's trace from the start of VLA control. The same ``seed`` and the
    same trajectories give the same initial resets (the three prompts of a scene run in separate batches with the
    same seed). With ``log``, each run also holds its MCAP-ready log."""
    horizon = HorizonLibrary(library, get_skill(skill).horizon_after_reference_s)
    trajectories = np.array([e.trajectory for e in episodes])
    config = ControlEnvConfig(randomization=protocol_randomization(skill), max_ee_error_m=math.inf)
    env = ForceTrackingEnv(skill, horizon, Variant.FCT, len(episodes), config, seed=seed, n_workers=1,
                           trajectories=trajectories, scene_overrides=[{"appearance": e.appearance} for e in episodes])
    loop = _ClosedLoop(env, controller, planner, [e.prompt for e in episodes], log)
    try:
        loop.after_step(0, env.sim.sense(), env.current_references(), np.ones(len(episodes), dtype=bool))
        outcomes = run_first_episodes(env, loop.act, after_step=loop.after_step)
    finally:
        loop.close()
        env.close()
    issued = np.stack(loop.issued, 1)  # (N, steps, 2): row k is the command executed during control step k + 1
    runs = []
    for e, (episode, outcome) in enumerate(zip(episodes, outcomes, strict=True)):
        start = loop.start_step
        n = len(outcome.palm_force_n)
        trace = EpisodeTrace(
            skill=skill, prompt_band=episode.band, issued_force_n=issued[e, start:n],
            measured_force_n=np.asarray(outcome.palm_force_n)[start:].reshape(-1, 2),
            ee_pos=np.asarray(outcome.ee_pos)[start:].reshape(-1, 4, 3),
            object_pose=np.asarray(outcome.object_pose)[start:].reshape(-1, 7) if outcome.object_pose else None,
            scene=library.scenes[episode.trajectory] | {"appearance": episode.appearance},
            terminated_early=outcome.fell)
        runs.append(ClosedLoopRun(trace, control_log(loop.rows[e], env.sim.model, loop.bodies) if log else None,
                                  loop.encoders[e].close()))
    return runs
