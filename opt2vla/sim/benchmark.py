"""Simulator and renderer throughput, each as a ratio to a baseline measured in the same run."""

from __future__ import annotations

import statistics
import time

import mujoco
import numpy as np
import torch

from opt2vla.robot import model as robot
from opt2vla.sim.batched import SUBSTEPS, BatchedSim, ResetNoise
from opt2vla.sim.render import CameraRenderer, fast_renderer
from opt2vla.skills import get_skill

ACTOR_OBS_DIM = 3 + 3 + 3 + 10 * 29 + 29 + 12 + 10 * 29 + 14 + 2
"""The paper's actor observation with G1's dimensions (646)."""
POLICY_GROUPS = {
    "policy": ["base_lin_vel_local", "base_ang_vel_local", "projected_gravity", "joint_pos", "joint_vel",
               "arm_torque", "palm_force", "ee_pos"]
}


def policy_mlp(obs_dim: int = ACTOR_OBS_DIM, hidden: tuple[int, ...] = (512, 256, 128), n_actions: int = 29):
    """rsl-rl's default actor shape: ELU MLP 512-256-128."""
    layers: list[torch.nn.Module] = []
    for d_in, d_out in zip((obs_dim, *hidden), hidden, strict=False):
        layers += [torch.nn.Linear(d_in, d_out), torch.nn.ELU()]
    layers.append(torch.nn.Linear(hidden[-1], n_actions))
    return torch.nn.Sequential(*layers).eval()


def _raw_physics_rate(sim: BatchedSim, n_physics_steps: int) -> float:
    sim.reset(noise=ResetNoise())
    start = time.perf_counter()
    sim.step_physics(n_physics_steps)
    return sim.num_envs * n_physics_steps / (time.perf_counter() - start)


def _control_rate(sim: BatchedSim, mlp: torch.nn.Module, n_control_steps: int) -> float:
    """Control steps/s with the MLP choosing every action from the simulations' observations."""
    sim.reset(noise=ResetNoise())
    pad = ACTOR_OBS_DIM - sim.observations(POLICY_GROUPS, ids=np.arange(1))["policy"].shape[1]

    def policy(ids: np.ndarray) -> np.ndarray:
        obs = sim.observations(POLICY_GROUPS, ids=ids)["policy"]
        with torch.inference_mode():
            # Padding stands in for the histories the RL observation adds; the MLP does the full-size work.
            action = mlp(torch.nn.functional.pad(obs, (0, pad))).numpy()
        return sim.default_joint_pos + 0.0 * action

    start = time.perf_counter()
    sim.run_closed_loop(policy, n_control_steps)
    return sim.num_envs * n_control_steps / (time.perf_counter() - start)


def bench_sim(num_envs: int = 256, n_control_steps: int = 100, repeats: int = 3, skill: str = "box_pickup") -> dict:
    torch.set_num_threads(1)
    sk = get_skill(skill)
    sim = BatchedSim(sk, [sk.default_params()] * num_envs)
    mlp = policy_mlp()
    raw, ctrl = [], []
    try:
        for _ in range(repeats):
            raw.append(_raw_physics_rate(sim, n_control_steps * SUBSTEPS))
            ctrl.append(_control_rate(sim, mlp, n_control_steps))
    finally:
        sim.close()
    raw_rate, ctrl_rate = statistics.median(raw), statistics.median(ctrl)
    return {
        "skill": skill,
        "num_envs": num_envs,
        "workers": len(sim.shards),
        "raw_physics_steps_per_s": raw_rate,
        "control_steps_per_s": ctrl_rate,
        "ratio": ctrl_rate * SUBSTEPS / raw_rate,
    }


def bench_render(n_frames: int = 100, repeats: int = 3, skill: str = "box_pickup") -> dict:
    """Bare ``mujoco.Renderer`` (fast visuals) vs the pipeline's chest camera, same scene and resolution."""
    sk = get_skill(skill)
    model = sk.make_model(sk.default_params())
    data = mujoco.MjData(model)
    data.qpos[: robot.default_qpos().size] = robot.default_qpos()
    mujoco.mj_forward(model, data)
    width, height = robot.CHEST_CAMERA_RESOLUTION
    bare_renderer = fast_renderer(model, width, height)
    camera = CameraRenderer(model)
    bare, pipeline = [], []
    try:
        for _ in range(repeats):
            start = time.perf_counter()
            for _ in range(n_frames):
                bare_renderer.update_scene(data, camera=robot.CHEST_CAMERA)
                bare_renderer.render()
            bare.append(n_frames / (time.perf_counter() - start))
            start = time.perf_counter()
            for _ in range(n_frames):
                camera.render(data)
            pipeline.append(n_frames / (time.perf_counter() - start))
    finally:
        bare_renderer.close()
        camera.close()
    bare_fps, pipeline_fps = statistics.median(bare), statistics.median(pipeline)
    return {"skill": skill, "resolution": [width, height], "bare_fps": bare_fps, "pipeline_fps": pipeline_fps,
            "ratio": pipeline_fps / bare_fps}
