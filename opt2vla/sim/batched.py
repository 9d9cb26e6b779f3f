"""N independent simulations of one skill scene: 1 kHz physics, 200 Hz control, PD inside every physics step.

Built on ``mujoco.batch.Batch``, one single-threaded batch per core: each simulation has its own scene parameters
written into per-simulation model fields (table height, box mass and pose, appearance). The control
interface is joint-position targets; the PD loop (``u = kp (q_cmd - q) - kd qdot``, clipped to the joint torque
limits) runs inside MuJoCo at every physics step.

Over 300 lines on purpose: the batch, its per-simulation model fields and its sensing read the same state arrays.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields

import mujoco
import mujoco.batch
import numpy as np
import torch
from pydantic import BaseModel
from tensordict import TensorDict

from opt2vla.geometry import quat_to_matrix
from opt2vla.robot import g1_constants as g1
from opt2vla.robot import model as robot
from opt2vla.skills.scene import Skill
from schemas.control import Randomization

PHYSICS_DT_S = robot.PHYSICS_TIMESTEP_S
CONTROL_DT_S = 0.005
SUBSTEPS = round(CONTROL_DT_S / PHYSICS_DT_S)
N_ROBOT_QPOS = 7 + len(g1.JOINT_NAMES)
N_ROBOT_QVEL = 6 + len(g1.JOINT_NAMES)
ARM_JOINT_IDS = np.array([g1.JOINT_NAMES.index(j) for j in g1.ARM_JOINT_NAMES])


_PAPER_RANDOMIZATION = Randomization()


@dataclass(frozen=True)
class ResetNoise:
    """Reset noise of the paper's randomization table (zero-mean Gaussian standard deviations), whose values are
    ``schemas.control.Randomization``'s."""

    joint_pos_rad: float = _PAPER_RANDOMIZATION.reset_joint_pos_std_rad
    joint_vel_rad_s: float = _PAPER_RANDOMIZATION.reset_joint_vel_std_rad_s
    base_lin_vel_m_s: float = _PAPER_RANDOMIZATION.reset_root_vel_std_m_s
    base_ang_vel_rad_s: float = _PAPER_RANDOMIZATION.reset_root_vel_std_m_s


NO_RESET_NOISE = ResetNoise(0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Sensing:
    """What the simulator measures, one row per simulation. Frames: world unless the name says ``_local``."""

    time_s: np.ndarray  # (N,)
    base_pos: np.ndarray  # (N, 3)
    base_quat: np.ndarray  # (N, 4) w, x, y, z
    base_lin_vel_local: np.ndarray  # (N, 3)
    base_ang_vel_local: np.ndarray  # (N, 3)
    projected_gravity: np.ndarray  # (N, 3) unit gravity direction in the base frame
    joint_pos: np.ndarray  # (N, 29)
    joint_vel: np.ndarray  # (N, 29)
    joint_torque: np.ndarray  # (N, 29) applied actuator torque, after clipping
    arm_torque: np.ndarray  # (N, 14)
    palm_force: np.ndarray  # (N, 2) left, right: contact normal force on the hand's contact face (N)
    palm_force_vec: np.ndarray  # (N, 2, 3) left, right: contact force on that face, world frame (N)
    wrist_wrench: np.ndarray  # (N, 2, 6) left, right: force (N) and torque (N m) of the wrist F/T sensors, hand frame
    ee_pos: np.ndarray  # (N, 4, 3) left palm, right palm, left foot, right foot

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))


def _sensor_slice(model: mujoco.MjModel, name: str) -> slice:
    sensor = model.sensor(name)
    return slice(int(sensor.adr[0]), int(sensor.adr[0] + sensor.dim[0]))


class _Shard:
    """A contiguous block of simulations in its own single-threaded ``mujoco.batch.Batch``, stepped by one worker
    thread. One batch per core (rather than one batch on all cores) lets a shard's physics, which releases the GIL,
    run while another shard's worker computes its next actions in Python."""

    def __init__(self, model: mujoco.MjModel, first_env: int, num_envs: int, seed: int):
        self.first = first_env
        self.stop = first_env + num_envs
        self.batch = mujoco.batch.Batch(model, nsim=num_envs, nthread=1)
        self.rng = np.random.default_rng(seed)
        self.fields = {name: self.batch.bind(name) for name in ("qpos", "qvel", "ctrl", "time", "sensordata")}

    def local(self, ids: np.ndarray) -> np.ndarray:
        """The ids of this shard among ``ids``, as local indices."""
        return ids[(ids >= self.first) & (ids < self.stop)] - self.first


class BatchedSim:
    """``num_envs`` simulations of ``skill``'s scene, one parameter set each, sharded over the cores."""

    def __init__(self, skill: Skill, params: Sequence[BaseModel], n_workers: int | None = None, seed: int = 0):
        if not params:
            raise ValueError("BatchedSim needs at least one parameter set")
        self.skill = skill
        self.model = skill.nominal_model
        self.num_envs = len(params)
        n_workers = min(n_workers or _available_cores(), self.num_envs)
        bounds = np.linspace(0, self.num_envs, n_workers + 1).astype(int)
        self.shards = [
            _Shard(self.model, int(a), int(b - a), seed=seed * 1000 + k)
            for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:], strict=True))
        ]
        for i, p in enumerate(params):
            shard = self._shard_of(i)
            skill.apply(p, lambda name, sh=shard, j=i - shard.first: sh.batch.expand(name)[j])
        for shard in self.shards:
            shard.batch.set_const()
        self._workers = ThreadPoolExecutor(max_workers=len(self.shards), thread_name_prefix="physics")
        self.default_joint_pos = robot.default_qpos()[7:]
        m = self.model
        self._torque = _sensor_slice_range(m, [robot.joint_torque_sensor_name(j) for j in g1.JOINT_NAMES])
        self._ee = _sensor_slice_range(m, [robot.ee_pos_sensor_name(s) for s in g1.END_EFFECTOR_SITES])
        self._palm = [_sensor_slice(m, robot.palm_force_sensor_name(side)) for side in g1.HANDS]
        self._palm_normal = _sensor_slice_range(m, [robot.palm_normal_sensor_name(side) for side in g1.HANDS])
        self._face_sign = face_signs(skill)
        self._wrist = _sensor_slice_range(m, [n for side in g1.HANDS for n in robot.wrist_sensor_names(side)])
        self.reset()

    def _shard_of(self, env: int) -> _Shard:
        return next(s for s in self.shards if s.first <= env < s.stop)

    def _gather(self, name: str, ids: np.ndarray | None) -> np.ndarray:
        if ids is None:
            return np.concatenate([s.fields[name] for s in self.shards])
        ids = np.asarray(ids)
        out = np.empty((len(ids), *self.shards[0].fields[name].shape[1:]))
        for shard in self.shards:
            mask = (ids >= shard.first) & (ids < shard.stop)
            if mask.any():
                out[mask] = shard.fields[name][ids[mask] - shard.first]
        return out

    def _each_shard(self, work: Callable[[_Shard], None]) -> None:
        for future in [self._workers.submit(work, shard) for shard in self.shards]:
            future.result()

    def reset(self, ids: np.ndarray | None = None, noise: ResetNoise = ResetNoise()) -> None:
        """Robot at the default standing pose plus reset noise; objects at their scene placement; time 0."""
        ids = np.arange(self.num_envs) if ids is None else np.asarray(ids)
        for shard in self.shards:
            self._reset_shard(shard, shard.local(ids), noise)

    def _reset_shard(self, shard: _Shard, local: np.ndarray, noise: ResetNoise) -> None:
        if local.size == 0:
            return
        batch, rng, n = shard.batch, shard.rng, len(local)
        batch.reset(local, stage=mujoco.mjtStage.mjSTAGE_NONE)
        expanded = batch.expanded("qpos0")
        qpos = np.tile(self.model.qpos0, (n, 1)) if expanded is None else expanded[local].copy()
        qpos[:, :7] = robot.default_qpos()[:7]
        qpos[:, 7:N_ROBOT_QPOS] = self.default_joint_pos + rng.normal(0, noise.joint_pos_rad, (n, 29))
        qvel = np.zeros((n, self.model.nv))
        qvel[:, 0:3] = rng.normal(0, noise.base_lin_vel_m_s, (n, 3))
        qvel[:, 3:6] = rng.normal(0, noise.base_ang_vel_rad_s, (n, 3))
        qvel[:, 6:N_ROBOT_QVEL] = rng.normal(0, noise.joint_vel_rad_s, (n, 29))
        shard.fields["qpos"][local] = qpos
        shard.fields["qvel"][local] = qvel
        shard.fields["ctrl"][local] = self.default_joint_pos
        batch.forward(local)

    def apply_params(self, ids: np.ndarray, params: Sequence[BaseModel]) -> None:
        """Re-apply scene parameters to simulations ``ids`` (e.g. a per-episode table height); they take effect at
        the next ``reset`` of those simulations. Constants are not recomputed: for poses and sizes, not masses."""
        for i, p in zip(np.asarray(ids), params, strict=True):
            shard = self._shard_of(int(i))
            self.skill.apply(p, lambda name, sh=shard, j=int(i) - shard.first: sh.batch.expand(name)[j])

    def set_robot_state(self, ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Place the robots of ``ids`` at ``qpos`` (len(ids), 36) with ``qvel`` (len(ids), 35); objects keep
        their state. Derived quantities are recomputed."""
        ids = np.asarray(ids)
        for shard in self.shards:
            mask = (ids >= shard.first) & (ids < shard.stop)
            if mask.any():
                local = ids[mask] - shard.first
                shard.fields["qpos"][local, :N_ROBOT_QPOS] = qpos[mask]
                shard.fields["qvel"][local, :N_ROBOT_QVEL] = qvel[mask]
                shard.batch.forward(local)

    def set_pd(self, ids: np.ndarray, kp: np.ndarray, kd: np.ndarray) -> None:
        """Per-simulation PD gains (len(ids), 29): the actuators compute ``kp (q_cmd - q) - kd qdot``. Motor
        strength scales both (``strength * kp``, ``strength * kd``)."""
        ids = np.asarray(ids)
        for shard in self.shards:
            mask = (ids >= shard.first) & (ids < shard.stop)
            if mask.any():
                local = ids[mask] - shard.first
                gain, bias = shard.batch.expand("actuator_gainprm"), shard.batch.expand("actuator_biasprm")
                gain[local, :, 0] = kp[mask]
                bias[local, :, 1] = -kp[mask]
                bias[local, :, 2] = -kd[mask]

    def set_gravity(self, ids: np.ndarray, gravity: np.ndarray) -> None:
        """Per-simulation gravity vectors (len(ids), 3)."""
        ids = np.asarray(ids)
        for shard in self.shards:
            mask = (ids >= shard.first) & (ids < shard.stop)
            if mask.any():
                shard.batch.expand("opt.gravity")[ids[mask] - shard.first] = gravity[mask]

    def step(self, joint_pos_target: np.ndarray) -> None:
        """Hold ``joint_pos_target`` (N, 29) for one control period (5 physics steps of PD), on all cores."""
        target = np.broadcast_to(joint_pos_target, (self.num_envs, len(g1.JOINT_NAMES)))

        def work(shard: _Shard) -> None:
            shard.fields["ctrl"][:] = target[shard.first : shard.stop]
            shard.batch.step(nstep=SUBSTEPS)

        self._each_shard(work)

    def step_physics(self, n_physics_steps: int) -> None:
        """Advance every simulation with its controls held (the raw physics baseline of the benchmarks)."""
        self._each_shard(lambda shard: shard.batch.step(nstep=n_physics_steps))

    def run_closed_loop(
        self,
        policy: Callable[[np.ndarray], np.ndarray],
        n_control_steps: int,
        after_step: Callable[[np.ndarray], None] | None = None,
    ) -> None:
        """Each shard's worker repeats: ``targets = policy(ids)``, one control step, ``after_step(ids)``.

        The shards run concurrently, so Python work of one overlaps physics of the other. ``policy`` and
        ``after_step`` receive the global ids of one shard, may call :meth:`sense`, :meth:`observations` and
        :meth:`reset` for those ids only, and must be thread-safe across shards.
        """

        def work(shard: _Shard) -> None:
            ids = np.arange(shard.first, shard.stop)
            for _ in range(n_control_steps):
                shard.fields["ctrl"][:] = policy(ids)
                shard.batch.step(nstep=SUBSTEPS)
                if after_step is not None:
                    after_step(ids)

        self._each_shard(work)

    def close(self) -> None:
        self._workers.shutdown(wait=True)

    def qpos(self, ids: np.ndarray | None = None) -> np.ndarray:
        """Generalized coordinates (N, nq): the robot's first (``N_ROBOT_QPOS``), then the scene's free bodies."""
        return self._gather("qpos", ids)

    def sense(self, ids: np.ndarray | None = None) -> Sensing:
        qpos, qvel, sensors = self._gather("qpos", ids), self._gather("qvel", ids), self._gather("sensordata", ids)
        n = qpos.shape[0]
        rot_t = np.swapaxes(quat_to_matrix(qpos[:, 3:7]), 1, 2)
        inward = self._face_sign[None, :, None] * sensors[:, self._palm_normal].reshape(n, 2, 3)
        faces = [face_contact_force(robot.palm_contact_slots(sensors[:, s]), inward[:, h])
                 for h, s in enumerate(self._palm)]
        torque = sensors[:, self._torque]
        return Sensing(
            time_s=self._gather("time", ids),
            base_pos=qpos[:, 0:3],
            base_quat=qpos[:, 3:7],
            base_lin_vel_local=np.einsum("nij,nj->ni", rot_t, qvel[:, 0:3]),
            base_ang_vel_local=qvel[:, 3:6],
            projected_gravity=-rot_t[:, :, 2],
            joint_pos=qpos[:, 7:N_ROBOT_QPOS],
            joint_vel=qvel[:, 6:N_ROBOT_QVEL],
            joint_torque=torque,
            arm_torque=torque[:, ARM_JOINT_IDS],
            palm_force=np.stack([normal for normal, _ in faces], 1),
            palm_force_vec=np.stack([vector for _, vector in faces], 1),
            wrist_wrench=sensors[:, self._wrist].reshape(n, 2, 6),
            ee_pos=sensors[:, self._ee].reshape(n, 4, 3),
        )

    def observations(
        self, groups: Mapping[str, Sequence[str]], sensing: Sensing | None = None, ids: np.ndarray | None = None
    ) -> TensorDict:
        """A TensorDict of named observation groups (rsl-rl's contract), each the concatenation of Sensing fields."""
        sensing = self.sense(ids) if sensing is None else sensing
        n = sensing.time_s.shape[0]
        unknown = {f for names in groups.values() for f in names} - set(Sensing.field_names())
        if unknown:
            raise KeyError(f"unknown sensing fields {sorted(unknown)} (allowed: {', '.join(Sensing.field_names())})")
        out = {
            group: torch.from_numpy(
                np.concatenate([getattr(sensing, f).reshape(n, -1) for f in names], axis=1)
            ).float()
            for group, names in groups.items()
        }
        return TensorDict(out, batch_size=[n])

    def get_data(self, env: int) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """One simulation as a model and data with derived quantities computed (for rendering or inspection). The
        model is a copy (~50 ms): to follow a simulation over time, keep it and refresh the data with
        :meth:`refresh_data`."""
        shard = self._shard_of(env)
        model = shard.batch.get_model(env - shard.first)
        return model, self.refresh_data(env, model, shard.batch.get_data(env - shard.first))

    def refresh_data(self, env: int, model: mujoco.MjModel, data: mujoco.MjData) -> mujoco.MjData:
        """Copy simulation ``env``'s current state into ``data`` (made by :meth:`get_data` with ``model``) and
        compute its derived quantities."""
        shard = self._shard_of(env)
        shard.batch.get_data(env - shard.first, data)
        mujoco.mj_forward(model, data)
        return data


SENSOR_NORMAL_SIGN = -1.0
"""A contact sensor's normal points from its own geom (the hand) to the other: the force on the hand is against it."""


FACE_CONE_COS = float(np.cos(np.radians(45.0)))
"""A contact belongs to a hand face when its normal force on the hand is within 45 degrees of the face's inward
normal (the box collider's faces are 90 degrees apart)."""


def face_signs(skill: Skill) -> np.ndarray:
    """(2,): per hand, the sign that turns the palm's outward normal into its contact face's inward normal: -1 for
    the palm face (pressed, it is pushed against its outward normal), +1 for the back of the hand (the shelf push)."""
    return np.array([1.0 if skill.contact_faces.get(h) is not None and skill.contact_faces[h].face == "back" else -1.0
                     for h in range(len(g1.HANDS))])


def face_contact_force(slots: np.ndarray, inward: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The normal force (...,) and the world-frame force on the hand (..., 3) of the contacts on one face of a hand,
    from its contact sensor's slots (..., slots, 9: contact-frame force, normal, first tangent;
    ``robot.PALM_CONTACT_FIELDS``; empty slots are zeros) and the face's inward normal (..., 3, world). The label is
    the face's, not the collider's: a box resting on the back of a pressing palm does not add to its force."""
    force, normal, tangent = slots[..., 0:3], slots[..., 3:6], slots[..., 6:9]
    on_face = np.einsum("...si,...i->...s", SENSOR_NORMAL_SIGN * normal, inward) >= FACE_CONE_COS
    frame = np.stack([normal, tangent, np.cross(normal, tangent)], -2)  # rows: the contact frame's axes
    world = SENSOR_NORMAL_SIGN * np.einsum("...si,...sij->...sj", force, frame)
    return (force[..., 0] * on_face).sum(axis=-1), (world * on_face[..., None]).sum(axis=-2)


def _sensor_slice_range(model: mujoco.MjModel, names: Sequence[str]) -> np.ndarray:
    return np.concatenate([np.arange(_sensor_slice(model, n).start, _sensor_slice(model, n).stop) for n in names])


def _available_cores() -> int:
    return len(os.sched_getaffinity(0))
