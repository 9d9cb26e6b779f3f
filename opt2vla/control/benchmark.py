"""PPO training throughput (collection and updates) against the raw physics ceiling on the same cores."""

from __future__ import annotations

import time

import torch
from rsl_rl.runners import OnPolicyRunner

from opt2vla.control.env import ForceTrackingEnv
from opt2vla.control.references import ReferenceLibrary
from opt2vla.control.training import runner_config
from opt2vla.sim.batched import SUBSTEPS
from schemas.control import PPOSettings, Variant


def bench_ppo(library: ReferenceLibrary, skill: str, num_envs: int = 128, iterations: int = 3,
              variant: Variant = Variant.FCT) -> dict:
    settings = PPOSettings(num_envs=num_envs, iterations=iterations)
    torch.set_num_threads(settings.torch_threads)  # as in training: the update uses both cores
    env = ForceTrackingEnv(skill, library, variant, num_envs, seed=0)
    try:
        start = time.perf_counter()
        env.sim.step_physics(100 * SUBSTEPS)
        raw_physics = num_envs * 100 * SUBSTEPS / (time.perf_counter() - start)
        env.sim.reset()
        runner = OnPolicyRunner(env, runner_config(settings), log_dir=None, device="cpu")
        runner.learn(num_learning_iterations=1)  # warm-up: first-iteration allocations
        start = time.perf_counter()
        runner.learn(num_learning_iterations=iterations)
        control = iterations * settings.num_steps_per_env * num_envs / (time.perf_counter() - start)
    finally:
        env.close()
    ceiling = raw_physics / SUBSTEPS
    return {"skill": skill, "variant": variant.value, "num_envs": num_envs, "control_steps_per_s": control,
            "raw_ceiling_control_steps_per_s": ceiling, "ratio": control / ceiling}
