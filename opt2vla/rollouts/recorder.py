"""Recording controller rollouts: the FCT controller tracks TO trajectories while the chest camera, proprioception,
torques, commands and forces are sampled at 50 Hz (dataset frames) and 200 Hz (the MCAP log).

Episodes run in batches, one simulation each, with the evaluation protocol's conditions (reset noise only), so the
recorded force is what the controller realizes; every episode's scene (pose, mass, table height) is its TO
trajectory's, its appearance is drawn per episode. An episode ends when its trajectory ends or the robot falls (a
fall is recorded and marked).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import mujoco
import numpy as np

from opt2vla.control.env import ForceTrackingEnv, in_base_frame
from opt2vla.control.force_tracking import EVALUATION_RANDOMIZATION
from opt2vla.control.references import ReferenceLibrary, ReferenceSample
from opt2vla.control.rollout import Actor, run_first_episodes
from opt2vla.dataset.camera_stream import CameraEncoder, CameraFormat, CameraFrame
from opt2vla.dataset.mcap_log import ControlLog
from opt2vla.robot import g1_constants as g1
from opt2vla.sim.batched import CONTROL_DT_S, BatchedSim, Sensing
from opt2vla.sim.render import CameraRenderer
from opt2vla.skills import get_skill
from opt2vla.skills.success import CONTACT_THRESHOLD_N
from schemas.control import ControlEnvConfig, Variant
from schemas.dataset import DATASET_FPS, band_of

CONTROL_STEPS_PER_FRAME = int(round(1.0 / (DATASET_FPS * CONTROL_DT_S)))


@dataclass(frozen=True)
class EpisodeSpec:
    """One planned episode (a slot of the plan): a library trajectory (scene and force level), an appearance, and
    which attempt at the slot it is (``plan.retry``)."""

    index: int
    trajectory: int
    appearance: int
    attempt: int = 0


@dataclass
class RecordedEpisode:
    spec: EpisodeSpec
    skill: str
    target_force_n: float
    scene: dict
    seed: int
    frames: dict[str, np.ndarray]  # 50 Hz: "image" (F, H, W, 3) uint8, then the float vectors of schemas.dataset
    control: ControlLog  # 200 Hz
    camera: list[CameraFrame]  # 50 Hz, encoded for the MCAP log
    fell: bool
    success: bool
    force_mae_n: float | None
    measured_force_n: float | None
    metadata: dict = field(default_factory=dict)

    @property
    def prompt(self) -> str:
        return get_skill(self.skill).prompt(self.target_force_n)

    @property
    def band(self) -> str:
        return band_of(self.target_force_n)

    def summary(self) -> dict:
        """The per-episode metadata row of the release."""
        return {"episode": self.spec.index, "attempt": self.spec.attempt, "skill": self.skill, "prompt": self.prompt,
                "band": self.band, "target_force_n": self.target_force_n, "trajectory": self.spec.trajectory,
                "scene": self.scene, "appearance": self.spec.appearance, "box_mass_kg": self.scene.get("box_mass_kg"),
                "table_height_m": self.scene.get("table_height_m"), "table_friction": self.scene.get("table_friction"),
                "seed": self.seed, "frames": len(self.camera),
                "fell": self.fell, "success": self.success, "force_mae_n": self.force_mae_n,
                "measured_force_n": self.measured_force_n, **self.metadata}


def robot_body_ids(model: mujoco.MjModel) -> np.ndarray:
    """The robot's bodies (those under the G1's root), the ``/tf`` frames of an episode log."""
    return np.flatnonzero(model.body_rootid == model.body_rootid[model.body(g1.BASE_BODY).id])


def state_vector(s: Sensing) -> np.ndarray:
    """The release's ``observation.state`` (N, 78) of every simulation: joint positions and velocities, base angular
    velocity, projected gravity, measured arm torques."""
    return np.concatenate([s.joint_pos, s.joint_vel, s.base_ang_vel_local, s.projected_gravity, s.arm_torque], 1)


def log_row(s: Sensing, e: int, data: mujoco.MjData, bodies: np.ndarray, t_s: float, ee_target: np.ndarray,
            force_ref: np.ndarray) -> dict[str, np.ndarray | float]:
    """Simulation ``e``'s 200 Hz log row (``data`` refreshed to its state), with the commanded targets (world), the
    palm forces and the wrist wrenches of this step."""
    return {"t_s": t_s, "joint_pos": s.joint_pos[e], "joint_vel": s.joint_vel[e], "joint_torque": s.joint_torque[e],
            "ee_target": ee_target, "ee_pos": s.ee_pos[e], "force_ref": force_ref, "palm_force": s.palm_force[e],
            "palm_force_vec": s.palm_force_vec[e], "wrist_wrench": s.wrist_wrench[e],
            "body_pos": data.xpos[bodies].copy(), "body_quat": data.xquat[bodies].copy()}


def control_log(rows: dict[str, list], model: mujoco.MjModel, bodies: np.ndarray) -> ControlLog:
    """One episode's log rows (:func:`log_row`, appended per key) as the MCAP writer's ``ControlLog``."""
    log = {k: np.asarray(v) for k, v in rows.items()}
    return ControlLog(
        t_s=log["t_s"], joint_names=g1.JOINT_NAMES, joint_pos=log["joint_pos"], joint_vel=log["joint_vel"],
        joint_torque=log["joint_torque"], ee_target=log["ee_target"], ee_pos=log["ee_pos"],
        force_ref=log["force_ref"], palm_force=log["palm_force"], palm_force_vec=log["palm_force_vec"],
        wrist_wrench=log["wrist_wrench"],
        body_names=tuple(model.body(int(b)).name for b in bodies), body_pos=log["body_pos"],
        body_quat=log["body_quat"])


class SimulationViews:
    """Each simulation's model (fetched once: a batch model copy costs ~50 ms) and a reused data refreshed per step."""

    def __init__(self, sim: BatchedSim):
        self.sim = sim
        self.models, self.datas = zip(*(sim.get_data(e) for e in range(sim.num_envs)), strict=True)

    def __call__(self, env: int) -> tuple[mujoco.MjModel, mujoco.MjData]:
        return self.models[env], self.sim.refresh_data(env, self.models[env], self.datas[env])


def record_batch(skill: str, library: ReferenceLibrary, act: Actor, specs: list[EpisodeSpec], seed: int,
                 metadata: dict | None = None, camera_format: CameraFormat = "h264") -> list[RecordedEpisode]:
    """Run ``specs`` at once (one simulation each) with ``act`` in the loop (the FCT student, or the teacher) and
    record every episode (the MCAP log's camera as ``camera_format``)."""
    trajectories = np.array([s.trajectory for s in specs])
    env = ForceTrackingEnv(skill, library, Variant.FCT, len(specs),
                           ControlEnvConfig(randomization=EVALUATION_RANDOMIZATION), seed=seed, n_workers=1,
                           trajectories=trajectories, scene_overrides=[{"appearance": s.appearance} for s in specs])
    model = env.sim.model
    robot_bodies = robot_body_ids(model)
    object_body = get_skill(skill).object_body
    box_body = None if object_body is None else model.body(object_body).id
    logs: list[dict[str, list]] = [dict() for _ in specs]
    frames: list[dict[str, list]] = [dict() for _ in specs]
    encoders = [CameraEncoder(DATASET_FPS, camera_format) for _ in specs]
    camera = CameraRenderer(model)
    views = SimulationViews(env.sim)
    targets = library.target_force_n[trajectories]

    def capture(step: int, s: Sensing, ref: ReferenceSample, alive: np.ndarray) -> None:
        _capture(views, s, ref, step * CONTROL_DT_S, alive, robot_bodies, box_body,
                 camera if step % CONTROL_STEPS_PER_FRAME == 0 else None, logs, frames, encoders, targets)

    try:
        capture(0, env.sim.sense(), env.current_references(), np.ones(len(specs), dtype=bool))
        episode_scenes = [env.episode_scene(e) for e in range(len(specs))]
        outcomes = run_first_episodes(env, act, after_step=capture)
    finally:
        camera.close()
        env.close()
        encoded = [encoder.close() for encoder in encoders]
    episodes = []
    for e, (spec, outcome) in enumerate(zip(specs, outcomes, strict=True)):
        scene = json.loads(json.dumps(episode_scenes[e]))  # as simulated: the episode's draws (table friction)
        control = control_log(logs[e], model, robot_bodies)
        episodes.append(RecordedEpisode(
            spec=spec, skill=skill, target_force_n=float(targets[e]), scene=scene, seed=seed,
            frames={k: np.asarray(v) for k, v in frames[e].items()}, control=control, camera=encoded[e],
            fell=outcome.fell, success=outcome.success, force_mae_n=outcome.mae_n,
            measured_force_n=float(np.mean(outcome.measured_n)) if outcome.measured_n else None,
            metadata=dict(metadata or {})))
    return episodes


def _capture(views: SimulationViews, s: Sensing, ref, t_s: float, which: np.ndarray, robot_bodies: np.ndarray,
             box_body: int | None, camera: CameraRenderer | None, logs: list[dict], frames: list[dict],
             encoders: list[CameraEncoder], target_force_n: np.ndarray) -> None:
    """Append the 200 Hz log row of every recorded simulation and, with ``camera``, its 50 Hz dataset frame."""
    ee_target_local = in_base_frame(ref.ee_pos, s.base_pos, s.base_quat)
    ee_local = in_base_frame(s.ee_pos, s.base_pos, s.base_quat)
    state = state_vector(s)
    for e in np.flatnonzero(which):
        model, data = views(int(e))
        row = log_row(s, int(e), data, robot_bodies, t_s, ref.ee_pos[e], ref.contact_force_n[e])
        if box_body is not None:
            row["box"] = np.concatenate([data.xpos[box_body], data.xquat[box_body]])
        for key, value in row.items():
            logs[e].setdefault(key, []).append(value)
        if camera is None:
            continue
        image = camera.render(data, model).copy()
        encoders[e].add(t_s, image)
        frame = {
            "image": image,
            "observation.state": state[e],
            "action": np.concatenate([ee_target_local[e], ref.contact_force_n[e]]),
            "observation.ee_pos": ee_local[e],
            "observation.palm_force": s.palm_force[e],
            "observation.palm_force_vec": s.palm_force_vec[e].ravel(),
            "observation.wrist_wrench": s.wrist_wrench[e].ravel(),
            "observation.palm_contact": (s.palm_force[e] > CONTACT_THRESHOLD_N).astype(float),
            "target_force_n": np.array([target_force_n[e]]),
        }
        for key, value in frame.items():
            frames[e].setdefault(key, []).append(value)
