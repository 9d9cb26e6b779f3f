"""Exploration, not a factory command: where a PPO collection's wall time goes (cProfile of 3 rollouts of 24 steps,
128 box_pickup envs on the smoke library, FCT, seed 0, the update replaced by a storage clear). The batched
physics step's time is what ``opt2vla bench ppo`` reports as ``collection_ratio``; the rest splits into the
actor/critic inference, the env's observations and rewards, and rsl-rl's storage.

    OMP_NUM_THREADS=1 .venv/bin/python results/explorations/ppo_collection_profile.py
"""

import cProfile
import pstats
import time

import torch
from rsl_rl.runners import OnPolicyRunner

from cli.bench import _smoke_library
from opt2vla.control.env import ForceTrackingEnv
from opt2vla.control.training import runner_config
from schemas.control import PPOSettings, Variant

library = _smoke_library("box_pickup")
settings = PPOSettings(num_envs=128, iterations=1)
torch.set_num_threads(settings.torch_threads)
env = ForceTrackingEnv("box_pickup", library, Variant.FCT, 128, seed=0)
runner = OnPolicyRunner(env, runner_config(settings), log_dir=None, device="cpu")
runner.alg.update = lambda: (runner.alg.storage.clear(), {})[1]
runner.learn(num_learning_iterations=1)  # warm-up
profile = cProfile.Profile()
profile.enable()
start = time.perf_counter()
runner.learn(num_learning_iterations=3)
print(f"collection of 3 x 24 steps x 128 envs: {time.perf_counter() - start:.2f} s")
profile.disable()
env.close()
pstats.Stats(profile).sort_stats("cumulative").print_stats(25)
