"""Recording controller rollouts: the FCT controller tracks TO trajectories while the chest camera, proprioception,
torques, commands and forces are sampled at 50 Hz (dataset frames) and 200 Hz (the MCAP log).

Episodes run in batches, one simulation each, with the evaluation protocol's conditions (reset noise only), so the
recorded force is what the controller realizes; every episode's scene (pose, mass, table height) is its TO
trajectory's, its appearance is drawn per episode. An episode ends when its trajectory ends or the robot falls (a
fall is recorded and marked).
"""

from __future__ import annotations

import io
import json
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np
import torch
from PIL import Image

from opt2vla.control.env import ForceTrackingEnv, in_base_frame
from opt2vla.control.references import ReferenceLibrary
from opt2vla.dataset.mcap_log import ControlLog
from opt2vla.evaluation.force_tracking import EVALUATED_HANDS, EVALUATION_RANDOMIZATION, sustained_window
from opt2vla.robot import g1_constants as g1
from opt2vla.sim.batched import CONTROL_DT_S, BatchedSim, Sensing
from opt2vla.sim.render import CameraRenderer
from opt2vla.skills.box_pickup import box_pickup_success
from opt2vla.skills.shelf_push import shelf_push_success
from opt2vla.skills.wipe import wipe_success
from schemas.control import ControlEnvConfig, Variant
from schemas.dataset import DATASET_FPS, band_of, prompt

CONTROL_STEPS_PER_FRAME = int(round(1.0 / (DATASET_FPS * CONTROL_DT_S)))
CONTACT_THRESHOLD_N = 0.5
JPEG_QUALITY = 85
BOX_BODY = {"box_pickup": "pickup_box", "shelf_push": "shelf_box"}


@dataclass(frozen=True)
class EpisodeSpec:
    """One planned episode: a library trajectory (scene and force level) and an appearance."""

    index: int
    trajectory: int
    appearance: int


@dataclass
class RecordedEpisode:
    spec: EpisodeSpec
    skill: str
    target_force_n: float
    scene: dict
    seed: int
    frames: dict[str, np.ndarray]  # 50 Hz: "image" (F, H, W, 3) uint8, then the float vectors of schemas.dataset
    control: ControlLog  # 200 Hz
    jpegs: list[tuple[float, bytes]]
    fell: bool
    success: bool
    force_mae_n: float | None
    measured_force_n: float | None
    metadata: dict = field(default_factory=dict)

    @property
    def prompt(self) -> str:
        return prompt(self.skill, self.target_force_n)

    @property
    def band(self) -> str:
        return band_of(self.target_force_n)

    def summary(self) -> dict:
        """The per-episode metadata row of the release."""
        return {"episode": self.spec.index, "skill": self.skill, "prompt": self.prompt, "band": self.band,
                "target_force_n": self.target_force_n, "trajectory": self.spec.trajectory, "scene": self.scene,
                "appearance": self.spec.appearance, "box_mass_kg": self.scene.get("box_mass_kg"),
                "table_height_m": self.scene.get("table_height_m"), "seed": self.seed, "frames": len(self.jpegs),
                "fell": self.fell, "success": self.success, "force_mae_n": self.force_mae_n,
                "measured_force_n": self.measured_force_n, **self.metadata}


def _jpeg(image: np.ndarray) -> bytes:
    out = io.BytesIO()
    Image.fromarray(image).save(out, format="JPEG", quality=JPEG_QUALITY)
    return out.getvalue()


def _success(skill: str, scene: dict, sensing: dict[str, np.ndarray], box: np.ndarray) -> bool:
    if skill == "box_pickup":
        return box_pickup_success(box[:, :3], box[:, 3:], scene["table_height_m"])
    if skill == "shelf_push":
        return shelf_push_success(box[:, :3], box[:, 3:])
    hand = EVALUATED_HANDS[skill][0]
    return wipe_success(sensing["ee_pos"][:, hand, :2], sensing["palm_force"][:, hand] > CONTACT_THRESHOLD_N)


class _SimulationViews:
    """Each simulation's model (fetched once: a batch model copy costs ~50 ms) and a reused data refreshed per step."""

    def __init__(self, sim: BatchedSim):
        self.sim = sim
        self.models, self.datas = zip(*(sim.get_data(e) for e in range(sim.num_envs)), strict=True)

    def __call__(self, env: int) -> tuple[mujoco.MjModel, mujoco.MjData]:
        return self.models[env], self.sim.refresh_data(env, self.models[env], self.datas[env])


def record_batch(skill: str, library: ReferenceLibrary, policy: Callable[[torch.Tensor], torch.Tensor],
                 specs: list[EpisodeSpec], seed: int, metadata: dict | None = None) -> list[RecordedEpisode]:
    """Run ``specs`` at once (one simulation each) with ``policy`` (the FCT actor) and record every episode."""
    n = len(specs)
    trajectories = np.array([s.trajectory for s in specs])
    env = ForceTrackingEnv(skill, library, Variant.FCT, n, ControlEnvConfig(randomization=EVALUATION_RANDOMIZATION),
                           seed=seed, n_workers=1, trajectories=trajectories,
                           scene_overrides=[{"appearance": s.appearance} for s in specs])
    model = env.sim.model
    robot_root = model.body_rootid[model.body(g1.BASE_BODY).id]
    robot_bodies = np.flatnonzero(model.body_rootid == robot_root)
    box_body = model.body(BOX_BODY[skill]).id if skill in BOX_BODY else None
    hands = EVALUATED_HANDS[skill]
    n_steps = int(np.ceil(library.duration_s(trajectories).max() / CONTROL_DT_S))
    logs: list[dict[str, list]] = [dict() for _ in specs]
    frames: list[dict[str, list]] = [dict() for _ in specs]
    jpegs: list[list[tuple[float, bytes]]] = [[] for _ in specs]
    errors: list[list[float]] = [[] for _ in specs]
    measured: list[list[float]] = [[] for _ in specs]
    alive = np.ones(n, dtype=bool)
    fell = np.zeros(n, dtype=bool)
    camera = CameraRenderer(model)
    views = _SimulationViews(env.sim)
    try:
        obs = env.get_observations()
        _capture(views, env.sim.sense(), env.current_references(), 0.0, alive, robot_bodies, box_body, camera, logs,
                 frames, jpegs, library.target_force_n[trajectories])
        for step in range(1, n_steps + 1):
            with torch.inference_mode():
                obs, _, done, extras = env.step(policy(obs["policy"]))
            s, ref = env.last_sensing, env.last_reference
            window = sustained_window(skill, ref, library, trajectories, step * CONTROL_DT_S, hands) & alive
            for e in np.flatnonzero(window):
                force = s.palm_force[e, hands]
                errors[e].extend(np.abs(force - library.target_force_n[trajectories[e]]).tolist())
                measured[e].extend(force.tolist())
            record = alive.copy()
            ended = done.numpy()
            fell |= alive & ended & ~extras["time_outs"].numpy()
            alive &= ~ended
            _capture(views, s, ref, step * CONTROL_DT_S, record, robot_bodies, box_body,
                     camera if step % CONTROL_STEPS_PER_FRAME == 0 else None, logs, frames, jpegs,
                     library.target_force_n[trajectories])
            if not alive.any():
                break
    finally:
        camera.close()
        env.close()
    body_names = tuple(model.body(int(b)).name for b in robot_bodies)
    episodes = []
    for e, spec in enumerate(specs):
        log = {k: np.asarray(v) for k, v in logs[e].items()}
        scene = json.loads(json.dumps(library.scenes[spec.trajectory] | {"appearance": spec.appearance}))
        control = ControlLog(
            t_s=log["t_s"], joint_names=g1.JOINT_NAMES, joint_pos=log["joint_pos"], joint_vel=log["joint_vel"],
            joint_torque=log["joint_torque"], ee_target=log["ee_target"], ee_pos=log["ee_pos"],
            force_ref=log["force_ref"], palm_force=log["palm_force"], body_names=body_names,
            body_pos=log["body_pos"], body_quat=log["body_quat"])
        episodes.append(RecordedEpisode(
            spec=spec, skill=skill, target_force_n=float(library.target_force_n[spec.trajectory]), scene=scene,
            seed=seed, frames={k: np.asarray(v) for k, v in frames[e].items()}, control=control, jpegs=jpegs[e],
            fell=bool(fell[e]), success=_success(skill, scene, log, log.get("box", np.zeros((0, 7)))),
            force_mae_n=float(np.mean(errors[e])) if errors[e] else None,
            measured_force_n=float(np.mean(measured[e])) if measured[e] else None, metadata=dict(metadata or {})))
    return episodes


def _capture(views: _SimulationViews, s: Sensing, ref, t_s: float, which: np.ndarray, robot_bodies: np.ndarray,
             box_body: int | None, camera: CameraRenderer | None, logs: list[dict], frames: list[dict],
             jpegs: list[list], target_force_n: np.ndarray) -> None:
    """Append the 200 Hz log row of every recorded simulation and, with ``camera``, its 50 Hz dataset frame."""
    ee_target_local = in_base_frame(ref.ee_pos, s.base_pos, s.base_quat)
    ee_local = in_base_frame(s.ee_pos, s.base_pos, s.base_quat)
    for e in np.flatnonzero(which):
        model, data = views(int(e))
        row = {"t_s": t_s, "joint_pos": s.joint_pos[e], "joint_vel": s.joint_vel[e], "joint_torque": s.joint_torque[e],
               "ee_target": ref.ee_pos[e], "ee_pos": s.ee_pos[e], "force_ref": ref.contact_force_n[e],
               "palm_force": s.palm_force[e], "body_pos": data.xpos[robot_bodies].copy(),
               "body_quat": data.xquat[robot_bodies].copy()}
        if box_body is not None:
            row["box"] = np.concatenate([data.xpos[box_body], data.xquat[box_body]])
        for key, value in row.items():
            logs[e].setdefault(key, []).append(value)
        if camera is None:
            continue
        image = camera.render(data, model).copy()
        jpegs[e].append((t_s, _jpeg(image)))
        frame = {
            "image": image,
            "observation.state": np.concatenate([s.joint_pos[e], s.joint_vel[e], s.base_ang_vel_local[e],
                                                 s.projected_gravity[e], s.arm_torque[e]]),
            "action": np.concatenate([ee_target_local[e], ref.contact_force_n[e]]),
            "observation.ee_pos": ee_local[e],
            "observation.palm_force": s.palm_force[e],
            "observation.palm_contact": (s.palm_force[e] > CONTACT_THRESHOLD_N).astype(float),
            "target_force_n": np.array([target_force_n[e]]),
        }
        for key, value in frame.items():
            frames[e].setdefault(key, []).append(value)
