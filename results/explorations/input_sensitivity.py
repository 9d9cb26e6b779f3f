"""Exploration, not a factory command: what a saved FCT actor's action answers to. On teacher-driven states of a
library (every trajectory, seed 0, the evaluation's reset noise), every 10th control step of the episode's second
half: the mean change of the right-arm action when one input term is replaced by another environment's (the
action history, the joint-position history, the end-effector targets) or when the right palm's target moves 2 cm
forward, beside the teacher's own action change per 10 steps. A copycat student answers to its action history and
hardly to where the reference goes. Then, in closed loop (teacher, then student, executing their own actions),
the spread of each right-arm action and the palm's travel over the episode's second half.

    OMP_NUM_THREADS=1 .venv/bin/python results/explorations/input_sensitivity.py ACTOR.pt [LIBRARY.parquet]

ACTOR.pt: an actor state dict (``dagger_rounds.py`` writes one per round); without a library, the local preset's
stored wipe library."""

import sys

import numpy as np
import pyarrow.parquet as pq
import torch
from rsl_rl.runners import OnPolicyRunner

from opt2vla.control.env import ForceTrackingEnv
from opt2vla.control.observations import actor_columns
from opt2vla.control.references import ReferenceLibrary
from opt2vla.control.teacher import ARM_JOINTS
from opt2vla.control.training import runner_config
from opt2vla.control.force_tracking import EVALUATION_RANDOMIZATION
from schemas.control import ControlEnvConfig, Variant
from schemas.presets import get_preset
from tasks.to_generation import existing_library, load_library

preset = get_preset("local")
library = (ReferenceLibrary(pq.read_table(sys.argv[2])) if len(sys.argv) > 2
           else load_library(existing_library(preset.to_generation["wipe"], ".factory/store")))
n = len(library)
env = ForceTrackingEnv("wipe", library, Variant.FCT, n, ControlEnvConfig(randomization=EVALUATION_RANDOMIZATION),
                       seed=0, trajectories=np.arange(n))
actor = OnPolicyRunner(env, runner_config(preset.fct_training), log_dir=None, device="cpu").alg.actor
actor.load_state_dict(torch.load(sys.argv[1]))
actor.eval()
columns, right, other = actor_columns(Variant.FCT), ARM_JOINTS["right"], np.roll(np.arange(n), 1)
changes: dict[str, list[float]] = {k: [] for k in ("teacher per 10 steps", "action_history", "joint_pos_history",
                                                   "ref_ee_pos", "right palm target +2 cm")}
obs, previous = env.reset_all(), None
with torch.inference_mode():
    for t in range(env.max_episode_length):
        label = torch.from_numpy(env.teacher_action()).float()
        if t >= env.max_episode_length // 2 and t % 10 == 0:
            action = actor(obs)
            if previous is not None:
                changes["teacher per 10 steps"].append((label - previous).abs()[:, right].mean().item())
            previous = label
            for name in ("action_history", "joint_pos_history", "ref_ee_pos"):
                swapped = obs.clone()
                swapped["policy"][:, columns[name]] = obs["policy"][other][:, columns[name]]
                changes[name].append((actor(swapped) - action).abs()[:, right].mean().item())
            moved = obs.clone()
            moved["policy"][:, columns["ref_ee_pos"].start + 3] += 0.02  # right palm target x (pelvis frame)
            changes["right palm target +2 cm"].append((actor(moved) - action).abs()[:, right].mean().item())
        obs, *_ = env.step(label)

def second_half(drive) -> tuple[np.ndarray, float]:
    """One episode per env with ``drive(obs)`` executed: over the episode's second half, the std of each right-arm
    action (rad, mean over envs) and the right palm's mean horizontal travel (m)."""
    obs, actions, palm = env.reset_all(), [], []
    with torch.inference_mode():
        for t in range(env.max_episode_length):
            action = drive(obs)
            if t >= env.max_episode_length // 2:
                actions.append(np.asarray(action)[:, right])
                palm.append(env.sim.sense().ee_pos[:, 1, :2].copy())
            obs, *_ = env.step(torch.as_tensor(action, dtype=torch.float32))
    travel = np.linalg.norm(np.diff(np.array(palm), axis=0), axis=-1).sum(0).mean()
    return np.array(actions).std(0).mean(0), float(travel)


for name, values in changes.items():
    print(f"{name}: {np.mean(values):.4f} rad")
for who, drive in (("teacher", lambda obs: env.teacher_action()), ("student", lambda obs: actor(obs).numpy())):
    spread, travel = second_half(drive)
    print(f"{who} in the loop, second half: right-arm action std {np.round(spread, 3)} rad, palm travel "
          f"{travel * 100:.1f} cm")
env.close()
