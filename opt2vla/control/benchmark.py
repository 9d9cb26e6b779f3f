"""PPO training throughput (collection and updates) against the raw physics ceiling on the same cores.

Besides the ratio, the result splits an iteration into collection and update, and states the best ratio this
update cost allows (collection at the raw ceiling, update unchanged): on a CPU the update, not the simulator, is
what bounds PPO throughput.

``collection_ratio`` is the share of the collection's wall time spent in the batched physics step, i.e. control
steps/s collected with the policy in the loop over the raw physics rate *on the states the policy visits*. The
standing-robot ceiling (``raw_ceiling_control_steps_per_s``) is not that rate: a policy at its initial noise
flails, touches and falls, and MuJoCo steps those states several times slower than a robot standing still."""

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
        update_s, physics_s = _timed(runner.alg, "update"), _timed(env.sim, "step")
        start = time.perf_counter()
        runner.learn(num_learning_iterations=iterations)
        total_s = time.perf_counter() - start
    finally:
        env.close()
    samples = iterations * settings.num_steps_per_env * num_envs
    ceiling = raw_physics / SUBSTEPS
    update_total_s = sum(update_s)
    collection_s = total_s - update_total_s
    return {"skill": skill, "variant": variant.value, "num_envs": num_envs,
            "control_steps_per_s": samples / total_s, "raw_ceiling_control_steps_per_s": ceiling,
            "ratio": samples / total_s / ceiling,
            "collection_control_steps_per_s": samples / collection_s,
            "visited_states_physics_control_steps_per_s": samples / sum(physics_s),
            "collection_ratio": sum(physics_s) / collection_s,
            "update_s_per_iteration": update_total_s / iterations,
            "ratio_bound_by_update": (samples / ceiling) / (samples / ceiling + update_total_s)}


def _timed(owner: object, method: str) -> list[float]:
    """Wrap ``owner.method`` so that each call's duration is appended to the returned list."""
    durations: list[float] = []
    call = getattr(owner, method)

    def timed(*args: object, **kwargs: object) -> object:
        start = time.perf_counter()
        result = call(*args, **kwargs)
        durations.append(time.perf_counter() - start)
        return result

    setattr(owner, method, timed)
    return durations
