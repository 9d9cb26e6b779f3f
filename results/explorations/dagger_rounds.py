"""Exploration, not a factory command: train one FCT student as ``opt2vla stage fct`` does, with some settings
changed, and after each DAgger round score it on every library trajectory (seed 0, the evaluation's reset noise):
task success, force bias and MAE, the longest wipe stroke and the strokes per episode. Writes
``.runs/dagger_rounds/<TAG>/rounds.json`` and each round's actor.

    TAG=nocarry CARRY=0 OMP_NUM_THREADS=1 .venv/bin/python results/explorations/dagger_rounds.py

Environment: TAG (required), PRESET (local), SKILL (wipe), SEED (0), LIBRARY (a library.parquet instead of the
preset's stored one, e.g. from ``wipe_stroke_plan.py``); settings: STEPS (imitation steps per round),
ROUNDS, BATCH, LR; teacher: FORCE (force P gain), CARRY (carry_time_constant_s; 0 = no carry); HIST_NOISE (std
of noise on the action-history inputs during the regression); HIST_MASK=1: the action history is zeroed in every
observation (the copycat check); ARM_HZ: the arm PD's natural frequency (default 20 Hz; a more compliant arm turns
an action error into less force error). Needs the preset's TO library in .factory/store."""

import copy
import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch

from opt2vla.control import teacher, training
from opt2vla.control.env import ForceTrackingEnv
from opt2vla.control.references import ReferenceLibrary
from opt2vla.control.rollout import run_first_episodes
from opt2vla.control.force_tracking import EVALUATION_RANDOMIZATION
from opt2vla.robot import g1_constants
from opt2vla.skills.success import CONTACT_THRESHOLD_N, evaluated_hands
from opt2vla.skills.wipe import wipe_strokes
from schemas.control import ControlEnvConfig, Variant
from schemas.presets import get_preset
from tasks.to_generation import existing_library, load_library

skill, preset_name, tag = os.environ.get("SKILL", "wipe"), os.environ.get("PRESET", "local"), os.environ["TAG"]
gains = dataclasses.replace(
    teacher.TeacherGains(),
    force=float(os.environ.get("FORCE", 0.6)),
    carry_time_constant_s=float(os.environ.get("CARRY", 0.2)),
)
if "ARM_HZ" in os.environ:  # before any model is built: the MuJoCo actuators, the env's and the teacher's kp
    g1_constants.PD_NATURAL_FREQUENCY_HZ["arms"] = float(os.environ["ARM_HZ"])
_orig = teacher.PrivilegedTeacher.__init__


def patched(self, *a, **k):
    k["gains"] = gains
    _orig(self, *a, **k)


teacher.PrivilegedTeacher.__init__ = patched
preset = get_preset(preset_name)
base_settings = preset.fct_settings(skill)
settings = base_settings.model_copy(
    update={
        k: type(getattr(base_settings, k))(os.environ[v])
        for k, v in (
            ("imitation_steps", "STEPS"),
            ("imitation_rounds", "ROUNDS"),
            ("imitation_batch_size", "BATCH"),
            ("imitation_learning_rate", "LR"),
        )
        if v in os.environ
    }
)
print(tag, settings, gains, flush=True)
lib = (ReferenceLibrary(pq.read_table(os.environ["LIBRARY"])) if "LIBRARY" in os.environ
       else load_library(existing_library(preset.to_generation[skill], ".factory/store")))
out = Path(f".runs/dagger_rounds/{tag}")
out.mkdir(parents=True, exist_ok=True)
hand = evaluated_hands(skill)[0]


def act_with(actor):
    def act(_, obs):
        with torch.inference_mode():
            return actor(obs)

    return act


def details(actor, seed=0):
    index = np.arange(len(lib))
    env = ForceTrackingEnv(
        skill,
        lib,
        Variant.FCT,
        len(index),
        ControlEnvConfig(randomization=EVALUATION_RANDOMIZATION),
        seed=seed,
        trajectories=index,
    )
    try:
        outs = run_first_episodes(env, act_with(actor))
    finally:
        env.close()
    bias = [np.mean(o.measured_n) - lib.target_force_n[i] for i, o in zip(index, outs, strict=False) if o.measured_n]
    rows = []
    for _i, o in zip(index, outs, strict=False):
        f = np.asarray(o.palm_force_n)[:, hand]
        xy = np.asarray(o.ee_pos)[:, hand, :2]
        st = wipe_strokes(xy, f > CONTACT_THRESHOLD_N, np.array([1.0, 0.0])) if skill == "wipe" else []
        rows.append((max([s.length_m for s in st], default=0.0), len(st)))
    return {
        "success": float(np.mean([o.success for o in outs])),
        "bias_n": float(np.mean(bias)),
        "bias_min": float(np.min(bias)),
        "bias_max": float(np.max(bias)),
        "mae_n": float(np.mean([o.mae_n for o in outs if o.mae_n is not None])),
        "longest_stroke_cm": float(np.mean([r[0] for r in rows]) * 100),
        "strokes": float(np.mean([r[1] for r in rows])),
        "falls": float(np.mean([o.fell for o in outs])),
    }


HIST_NOISE = float(os.environ.get("HIST_NOISE", 0.0))
if HIST_NOISE:
    from opt2vla.control.observations import actor_columns

    cols = actor_columns(Variant.FCT)["action_history"]
    _orig_regress = training._regress

    def noisy_regress(actor, optimizer, data, target, settings, generator):
        """copycat remedy: the regression sees the action history with noise (a fresh draw per epoch)"""
        actor.train()
        loss = torch.tensor(float("nan"))
        steps = 0
        while steps < settings.imitation_steps:
            for ids in torch.randperm(len(target), generator=generator).split(settings.imitation_batch_size):
                batch = data[ids].clone()
                batch["policy"][:, cols] += HIST_NOISE * torch.randn(
                    batch["policy"][:, cols].shape, generator=generator
                )
                loss = torch.nn.functional.mse_loss(actor(batch), target[ids])
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                steps += 1
                if steps == settings.imitation_steps:
                    break
        return float(loss.detach())

    training._regress = noisy_regress
if os.environ.get("HIST_MASK") == "1":
    from opt2vla.control.observations import actor_columns

    masked = actor_columns(Variant.FCT)["action_history"]
    _orig_observe = ForceTrackingEnv._observe

    def observe_without_action_history(self, s, ref):
        """the actor (and the critic, which reads the same group) never sees its own previous actions"""
        obs = _orig_observe(self, s, ref)
        obs["policy"][:, masked] = 0.0
        return obs

    ForceTrackingEnv._observe = observe_without_action_history
_sel = training.selection_score
log = []


def selection(actor, env, seed):
    score = _sel(actor, env, seed)
    d = details(actor)
    log.append(
        {"round": len(log) + 1, "selection_success": score["success_rate"], "selection_mae": score["mae_n"], **d}
    )
    torch.save(copy.deepcopy(actor.state_dict()), out / f"actor_round{len(log)}.pt")
    print("ROUND", json.dumps(log[-1]), flush=True)
    (out / "rounds.json").write_text(json.dumps(log, indent=1))
    return score


training.selection_score = selection
t0 = time.time()
res = training.train_controller(skill, Variant.FCT, lib, settings, out, seed=int(os.environ.get("SEED", 0)))
print("trained", round(time.time() - t0), res.curves.get("imitation_action_mse"), flush=True)
