"""One closed-loop rollout of a ``ForceTrackingEnv``'s first episodes, shared by the force-tracking evaluation, the
rollout recorder and the teacher's evaluation: an actor in the loop, the sustained-contact force errors, falls, and
the trace the skill's success test reads.

Each environment's first episode only is scored (the env resets an ended episode at once; what follows is ignored).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from tensordict import TensorDict

from opt2vla.control.env import ForceTrackingEnv
from opt2vla.control.references import ReferenceSample
from opt2vla.sim.batched import CONTROL_DT_S, Sensing
from opt2vla.skills import get_skill
from opt2vla.skills.success import evaluated_hands, trace_success

Actor = Callable[[ForceTrackingEnv, TensorDict], torch.Tensor | np.ndarray]
"""Maps the env and its current observations to the next actions (N, 29)."""
StepHook = Callable[[int, Sensing, ReferenceSample, np.ndarray], None]
"""Called after every control step with the step number, the sensing and reference of that step (before any
reset) and which environments were still in their first episode during it."""


def policy_actor(policy: Callable[[torch.Tensor], torch.Tensor]) -> Actor:
    """A student policy (TorchScript or actor module) reading the ``policy`` observation group."""
    def act(env: ForceTrackingEnv, obs: TensorDict) -> torch.Tensor:
        with torch.inference_mode():
            return policy(obs["policy"])
    return act


def teacher_actor(env: ForceTrackingEnv, obs: TensorDict) -> np.ndarray:
    return env.teacher_action()


def replay_actor(env: ForceTrackingEnv, obs: TensorDict) -> np.ndarray:
    """The TO command open loop (set-points plus torque feedforward), as ``opt2vla replay`` runs it."""
    return env.expert_action(with_torque=True)


@dataclass
class EpisodeOutcome:
    """One environment's first episode."""

    force_errors_n: list[float] = field(default_factory=list)  # |measured - target| over the sustained window
    measured_n: list[float] = field(default_factory=list)
    palm_force_n: list[np.ndarray] = field(default_factory=list)  # (2,) per control step
    ee_pos: list[np.ndarray] = field(default_factory=list)  # (4, 3) per control step
    object_pose: list[np.ndarray] = field(default_factory=list)  # (7,) per control step, if the scene has one
    fell: bool = False
    success: bool = False

    @property
    def mae_n(self) -> float | None:
        return float(np.mean(self.force_errors_n)) if self.force_errors_n else None


def run_first_episodes(env: ForceTrackingEnv, act: Actor, after_step: StepHook | None = None) -> list[EpisodeOutcome]:
    """Run every environment's first episode with ``act`` in the loop; score force over the sustained window and
    the skill's success test on the trace. The env must replay fixed trajectories (``trajectories=``)."""
    skill, library, index = env.skill, env.library, env.fixed_trajectories
    hands = evaluated_hands(skill)
    outcomes = [EpisodeOutcome() for _ in index]
    alive = np.ones(len(index), dtype=bool)
    n_steps = int(np.ceil(library.duration_s(index).max() / CONTROL_DT_S))
    obs = env.get_observations()
    for step in range(1, n_steps + 1):
        action = act(env, obs)
        obs, _, done, extras = env.step(torch.as_tensor(action, dtype=torch.float32))
        s, ref, objects = env.last_sensing, env.last_reference, env.last_object_qpos
        window = sustained_window(skill, ref, library.target_force_n[index], library.duration_s(index),
                                  step * CONTROL_DT_S) & alive
        for e in np.flatnonzero(alive):
            out = outcomes[e]
            out.palm_force_n.append(s.palm_force[e])
            out.ee_pos.append(s.ee_pos[e])
            if objects.shape[1] >= 7:
                out.object_pose.append(objects[e, :7])
            if window[e]:
                force = s.palm_force[e, hands]
                out.force_errors_n.extend(np.abs(force - library.target_force_n[index[e]]).tolist())
                out.measured_n.extend(force.tolist())
        if after_step is not None:
            after_step(step, s, ref, alive.copy())
        ended = done.numpy()
        for e in np.flatnonzero(alive & ended & ~extras["time_outs"].numpy()):
            outcomes[e].fell = True  # falls and lost references, not time-outs
        alive &= ~ended
        if not alive.any():
            break
    for e, out in enumerate(outcomes):
        out.success = trace_success(
            skill, library.scenes[index[e]], np.asarray(out.ee_pos), np.asarray(out.palm_force_n),
            np.asarray(out.object_pose) if out.object_pose else None)
    return outcomes


def sustained_window(skill: str, ref: ReferenceSample, target_force_n: np.ndarray, duration_s: np.ndarray,
                     t_s: float) -> np.ndarray:
    """Which environments are in their sustained-contact window at time ``t_s``: the reference holds the evaluated
    hands in contact at the full target force (after the ramp); for pickup, the final 2 s of holding."""
    hands = evaluated_hands(skill)
    at_target = np.all(ref.hand_in_contact[:, hands], axis=1) & np.all(
        np.abs(ref.contact_force_n[:, hands] - target_force_n[:, None]) < 1e-6, axis=1)
    scored_last_s = get_skill(skill).force_scored_last_s
    if scored_last_s is not None:
        at_target &= t_s >= duration_s - scored_last_s
    return at_target
