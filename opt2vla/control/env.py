"""The force-tracking training environment: rsl-rl's VecEnv over ``BatchedSim``, driven by a TO reference library.

Each environment is assigned one scene of the library and, at every reset, one of that scene's trajectories (its
force level), starts at the trajectory's first knot with the paper's reset noise and per-episode randomization
(PD gains, motor strength, gravity, action delay), and is rewarded for tracking the references at 200 Hz. The
observation groups and rewards come from the paper's tables (``observations.py``, ``rewards.py``) with the variant's
masking; end-effector positions are expressed in the base frame.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from opt2vla.control.delay import ActionDelay
from opt2vla.control.history import History
from opt2vla.control.observations import HISTORY, LEAD_TIMES_S, group_terms
from opt2vla.control.randomization import EpisodeRandomization, observation_noise, sample_episode
from opt2vla.control.references import ReferenceLibrary, ReferenceSample
from opt2vla.control.rewards import RewardInputs, rewards
from opt2vla.control.teacher import PrivilegedTeacher
from opt2vla.geometry import orientation_error, quat_to_matrix
from opt2vla.robot import g1_constants as g1
from opt2vla.sim.batched import CONTROL_DT_S, N_ROBOT_QPOS, NO_RESET_NOISE, BatchedSim, Sensing
from opt2vla.skills import get_skill
from schemas.control import ControlEnvConfig, Variant

N_JOINTS = len(g1.JOINT_NAMES)
RESET_NOISE_MASKS = {
    "all": np.ones(N_JOINTS),
    "arms_and_legs": np.array([j not in g1.WAIST_JOINT_NAMES for j in g1.JOINT_NAMES], dtype=float),
    "arms": np.array([j in g1.ARM_JOINT_NAMES for j in g1.JOINT_NAMES], dtype=float),
}
"""Which joints' reset positions get noise (``Randomization.reset_noise_joints``)."""
IDENTITY_QUAT = np.array([1.0, 0.0, 0.0, 0.0])


class RunningStats:
    """Means of per-step quantities since the last ``clear`` (training curves)."""

    def __init__(self) -> None:
        self.sums: dict[str, float] = {}
        self.counts: dict[str, int] = {}

    def add(self, key: str, values: np.ndarray) -> None:
        self.sums[key] = self.sums.get(key, 0.0) + float(np.sum(values))
        self.counts[key] = self.counts.get(key, 0) + int(np.size(values))

    def mean(self, key: str) -> float:
        return self.sums.get(key, 0.0) / max(self.counts.get(key, 0), 1)

    def clear(self) -> None:
        self.sums.clear()
        self.counts.clear()


def in_base_frame(points: np.ndarray, base_pos: np.ndarray, base_quat: np.ndarray) -> np.ndarray:
    """World points (N, k, 3) in the base frame, flattened to (N, 3k)."""
    rot = quat_to_matrix(base_quat)
    local = np.einsum("nji,nkj->nki", rot, points - base_pos[:, None, :])
    return local.reshape(len(points), -1)


class ForceTrackingEnv(VecEnv):
    def __init__(self, skill: str, library: ReferenceLibrary, variant: Variant, num_envs: int,
                 config: ControlEnvConfig | None = None, seed: int = 0, n_workers: int | None = None,
                 trajectories: np.ndarray | None = None, scene_overrides: list[dict] | None = None):
        """``trajectories``: one library index per environment, replayed at every reset (evaluation, rollouts); by
        default each environment draws among its scene's trajectories. ``scene_overrides``: per environment, scene
        parameters that replace the library scene's (e.g. the appearance of a recorded episode)."""
        self.cfg = config or ControlEnvConfig()
        self.variant = Variant(variant)
        self.skill, self.library = skill, library
        self.fixed_trajectories = None if trajectories is None else np.asarray(trajectories, dtype=int)
        self.num_envs, self.num_actions, self.device = num_envs, N_JOINTS, "cpu"
        keys = [json.dumps(s, sort_keys=True) for s in library.scenes]
        scenes = list(dict.fromkeys(keys))
        if trajectories is None:
            self._trajectories_of = [np.array([i for i, k in enumerate(keys) if k == scene]) for scene in scenes]
            self._scene_of_env = np.arange(num_envs) % len(scenes)
        else:
            if len(trajectories) != num_envs:
                raise ValueError(f"{len(trajectories)} trajectories given for {num_envs} environments")
            self._trajectories_of = [np.array([int(i)]) for i in trajectories]
            self._scene_of_env = np.arange(num_envs)
            scenes = [keys[int(i)] for i in trajectories]
        sk = get_skill(skill)
        overrides = scene_overrides or [{} for _ in range(num_envs)]
        if len(overrides) != num_envs:
            raise ValueError(f"{len(overrides)} scene overrides given for {num_envs} environments")
        self._params = [sk.params_type(**(json.loads(scenes[s]) | o))
                        for s, o in zip(self._scene_of_env, overrides, strict=True)]
        self.sim = BatchedSim(sk, self._params, n_workers=n_workers, seed=seed)
        self.rng = np.random.default_rng(seed)
        self.max_episode_length = int(np.ceil(library.duration_s(np.arange(len(library))).max() / CONTROL_DT_S))
        self.episode_length_buf = torch.zeros(num_envs, dtype=torch.long)
        kp, kd = g1.pd_gains()
        self._kp0 = np.array([kp[j] for j in g1.JOINT_NAMES])
        self._kd0 = np.array([kd[j] for j in g1.JOINT_NAMES])
        self._kp, self._kd = np.tile(self._kp0, (num_envs, 1)), np.tile(self._kd0, (num_envs, 1))
        self._strength = np.ones((num_envs, N_JOINTS))
        self._ee_command_offset, self._force_command_offset = np.zeros((num_envs, 12)), np.zeros((num_envs, 2))
        self._torque_limit = self.sim.model.jnt_actfrcrange[1: 1 + N_JOINTS, 1]
        max_delay = int(np.rint(self.cfg.randomization.action_delay_s[1] / CONTROL_DT_S))
        self._delay = ActionDelay(num_envs, max_delay, N_JOINTS)
        self._joint_history = History(num_envs, HISTORY, N_JOINTS)
        self._action_history = History(num_envs, HISTORY, N_JOINTS)
        self._actions = np.zeros((3, num_envs, N_JOINTS))  # a_t, a_{t-1}, a_{t-2}
        self._prev_joint_vel = np.zeros((num_envs, N_JOINTS))
        self._trajectory = np.zeros(num_envs, dtype=int)
        self._t = np.zeros(num_envs)
        self._terms = group_terms(self.variant)
        self.teacher = PrivilegedTeacher(skill, self.sim.model, num_envs, self._kp0,
                                         force_loop=self.variant != Variant.MO,
                                         torque_feedforward=self.variant == Variant.FCT)
        self.stats = RunningStats()
        self._episode_params = list(self._params)
        self.reset_all()

    # episodes ---------------------------------------------------------------------------------------------------
    def _reset(self, ids: np.ndarray) -> None:
        n, dr = len(ids), self.cfg.randomization
        draw = sample_episode(dr, self.rng, n, N_JOINTS)
        self._trajectory[ids] = [self.rng.choice(self._trajectories_of[self._scene_of_env[i]]) for i in ids]
        self._apply_episode_scenes(ids, draw)
        self.sim.reset(ids, NO_RESET_NOISE)  # objects back at their placement; the robot state is set below
        self._t[ids] = 0.0
        ref = self.library.sample(self._trajectory[ids], self._t[ids])
        noise = self.rng.normal(0, dr.reset_joint_pos_std_rad, (n, N_JOINTS)) * RESET_NOISE_MASKS[dr.reset_noise_joints]
        qpos = np.concatenate([ref.base_pos, ref.base_quat, ref.joint_pos + noise], 1)
        qvel = np.concatenate([self.rng.normal(0, dr.reset_root_vel_std_m_s, (n, 6)),
                               self.rng.normal(0, dr.reset_joint_vel_std_rad_s, (n, N_JOINTS))], 1)
        self.sim.set_robot_state(ids, qpos, qvel)
        self._kp[ids] = self._kp0 * draw.kp_factor
        self._kd[ids] = self._kd0 * draw.kd_factor
        self._strength[ids] = draw.motor_strength
        self._ee_command_offset[ids] = draw.ee_command_offset_m
        self._force_command_offset[ids] = draw.force_command_offset_n
        self.sim.set_pd(ids, self._kp[ids] * draw.motor_strength, self._kd[ids] * draw.motor_strength)
        self.sim.set_gravity(ids, np.outer(draw.gravity_factor, self.sim.model.opt.gravity))
        self._delay.reset(ids, draw.action_delay_steps, np.zeros((n, N_JOINTS)))
        self._joint_history.reset(ids, qpos[:, 7:])
        self._action_history.reset(ids, np.zeros((n, N_JOINTS)))
        self._actions[:, ids] = 0.0
        self._prev_joint_vel[ids] = qvel[:, 6:]
        self.teacher.reset(ids)
        self.episode_length_buf[torch.as_tensor(ids)] = 0

    def _apply_episode_scenes(self, ids: np.ndarray, draw: EpisodeRandomization) -> None:
        """The scene of each episode: the library scene with the drawn table height offset and, where the skill
        has one, the drawn table friction (:meth:`episode_scene`). The teacher is told how far the friction is from
        the one the reference's drag was planned at."""
        fields = type(self._params[0]).model_fields
        updates = [{} for _ in ids]
        if "table_height_m" in fields and draw.table_height_offset_m.any():
            for u, i, o in zip(updates, ids, draw.table_height_offset_m, strict=True):
                u["table_height_m"] = self._params[i].table_height_m + o
        if "table_friction" in fields:
            planned = np.array([self.library.scenes[t].get("table_friction", self._params[i].table_friction)
                                for i, t in zip(ids, self._trajectory[ids], strict=True)])
            for u, mu in zip(updates, draw.table_friction, strict=True):
                u["table_friction"] = float(mu)
            self.teacher.friction_excess[ids] = draw.table_friction - planned
        for i, u in zip(ids, updates, strict=True):
            self._episode_params[i] = self._params[i].model_copy(update=u)
        if any(updates):
            self.sim.apply_params(ids, [self._episode_params[i] for i in ids])

    def episode_scene(self, env: int) -> dict:
        """The scene parameters of ``env``'s current episode, as applied (with the episode's draws)."""
        return self._episode_params[env].model_dump()

    def reset_all(self) -> TensorDict:
        """Start a new episode in every environment (after the imitation warm start)."""
        self._reset(np.arange(self.num_envs))
        self._obs = self._observe(self.sim.sense(), self.current_references())
        return self._obs

    def current_references(self) -> ReferenceSample:
        """The references at every environment's current time."""
        return self.library.sample(self._trajectory, self._t)

    # observations -----------------------------------------------------------------------------------------------
    def _observe(self, s: Sensing, ref: ReferenceSample) -> TensorDict:
        self._palm_force = s.palm_force  # what the teacher's force loop measures
        noise = observation_noise(self.cfg.randomization, self.rng, self.num_envs)
        ref_rot = quat_to_matrix(ref.base_quat)
        # the commands as the actor reads them, which the teacher follows (teacher_action)
        self._ee_command_offset_world = np.einsum("nij,nkj->nki", quat_to_matrix(s.base_quat),
                                                  self._ee_command_offset.reshape(self.num_envs, -1, 3))
        values = {
            "base_lin_vel": s.base_lin_vel_local + noise["base_lin_vel"],
            "base_ang_vel": s.base_ang_vel_local + noise["base_ang_vel"],
            "projected_gravity": s.projected_gravity + noise["projected_gravity"],
            "joint_pos_history": self._joint_history.flat(),
            "joint_vel": s.joint_vel + noise["joint_vel"],
            "ref_ee_pos": in_base_frame(ref.ee_pos, s.base_pos, s.base_quat) + self._ee_command_offset,
            "ref_ee_motion": self._ee_motion_ahead(ref, s),
            "action_history": self._action_history.flat(),
            "arm_torque": s.arm_torque,
            "ref_contact_force": ref.contact_force_n + self._force_command_offset,
            "base_pos": s.base_pos,
            "base_ori": orientation_error(np.broadcast_to(IDENTITY_QUAT, s.base_quat.shape), s.base_quat),
            "ee_pos": in_base_frame(s.ee_pos, s.base_pos, s.base_quat),
            "ref_base_pos": ref.base_pos,
            "ref_base_ori": orientation_error(np.broadcast_to(IDENTITY_QUAT, ref.base_quat.shape), ref.base_quat),
            "ref_base_lin_vel": np.einsum("nji,nj->ni", ref_rot, ref.base_lin_vel_world),
            "ref_base_ang_vel": ref.base_ang_vel_local,
            "ref_joint_pos": ref.joint_pos,
            "ref_arm_torque": ref.arm_torque,
            "contact_force": s.palm_force,
            "pd_gains": np.concatenate([self._kp, self._kd], 1),
            "motor_strength": self._strength,
        }
        return TensorDict({group: torch.from_numpy(np.concatenate([values[t.name] for t in terms], 1)).float()
                           for group, terms in self._terms.items()}, batch_size=[self.num_envs])

    def _ee_motion_ahead(self, ref: ReferenceSample, s: Sensing) -> np.ndarray:
        """How far the end-effector targets move over each of ``LEAD_TIMES_S``, in the base frame (N, 12 x leads);
        the episode's command offset cancels."""
        rot = quat_to_matrix(s.base_quat)
        return np.concatenate([
            np.einsum("nji,nkj->nki", rot, self.library.ee_pos(self._trajectory, self._t + lead) - ref.ee_pos)
            .reshape(self.num_envs, -1) for lead in LEAD_TIMES_S], 1)

    def get_observations(self) -> TensorDict:
        return self._obs

    # stepping ---------------------------------------------------------------------------------------------------
    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        action = np.clip(actions.detach().cpu().numpy().astype(float), -10.0, 10.0)
        self._actions = np.stack([action, self._actions[0], self._actions[1]])
        applied = self._delay(action)
        self.sim.step(self.sim.default_joint_pos + self.cfg.action_scale * applied)
        self._t += CONTROL_DT_S
        self.episode_length_buf += 1
        s, ref = self.sim.sense(), self.current_references()
        total, terms = rewards(self._reward_inputs(s, ref), self.variant)
        self._prev_joint_vel = s.joint_vel.copy()  # _reset writes into it: never alias the sensing
        fell = (s.base_pos[:, 2] < self.cfg.min_base_height_m) | (-s.projected_gravity[:, 2] < self.cfg.max_tilt_cos)
        lost = np.linalg.norm(s.ee_pos[:, :2] - ref.ee_pos[:, :2], axis=-1).max(axis=1) > self.cfg.max_ee_error_m
        timeout = self._t >= self.library.duration_s(self._trajectory)
        done = fell | lost | timeout
        in_contact = ref.hand_in_contact
        self.stats.add("reward_per_step", total)
        self.stats.add("fall_rate", fell)
        force_error = np.abs(s.palm_force - ref.contact_force_n)[in_contact]
        self.stats.add("contact_force_error_n", force_error)
        noise = observation_noise(self.cfg.randomization, self.rng, self.num_envs)["joint_pos"]
        self._joint_history.push(s.joint_pos + noise)
        self._action_history.push(action)
        extras = {"time_outs": torch.from_numpy(timeout & ~(fell | lost)),
                  "log": {f"/reward/{k}": float(v.mean()) for k, v in terms.items()}
                  | {"/termination/fell": float(fell.mean()), "/termination/lost_reference": float(lost.mean()),
                     "/tracking/contact_force_error_n": float(force_error.mean()) if force_error.size else 0.0}}
        self.last_sensing, self.last_reference = s, ref
        self.last_object_qpos = self.sim.qpos()[:, N_ROBOT_QPOS:]  # the scene's free bodies, before any reset
        if done.any():
            self._reset(np.flatnonzero(done))
            s, ref = self.sim.sense(), self.current_references()
        self._obs = self._observe(s, ref)
        return self._obs, torch.from_numpy(total).float(), torch.from_numpy(done), extras

    def teacher_action(self, ee_pos_world: np.ndarray | None = None,
                       contact_force_n: np.ndarray | None = None) -> np.ndarray:
        """The privileged teacher's action for the next control period (``teacher.py``), with the variant's loops:
        MO without the force loop and the TO torque feedforward, FC without the feedforward, FCT with both. It
        labels the states the student visits (DAgger, ``training.py``).

        The teacher follows the end-effector and force commands as the actor observes them, with their noise
        (the paper's noise on the references stands for the planner's command errors): a controller must track
        the command it is given. Labels computed from the clean references would be a function the actor cannot
        see, and its least-squares fit shrinks every commanded motion and force toward the data's mean (errors
        in variables): the local wipe student held its force to 1 N but stroked 2-5 cm of a 7 cm plan. The noise
        is one offset per episode (``randomization.sample_episode``), not a new draw each step: a teacher that
        followed a 2 cm jitter at 200 Hz shook the arms, and its labels could not be fit (action MSE 100x).

        ``ee_pos_world`` (N, 4, 3) and ``contact_force_n`` (N, 2), where given, replace those commands (a planner's,
        ``commanded_teacher.py``); the rest of the reference (the TO posture and torques, the contact phases) stays."""
        qpos = self.sim.qpos()
        ref = self.library.sample(self._trajectory, self._t + CONTROL_DT_S)
        ee = ref.ee_pos + self._ee_command_offset_world if ee_pos_world is None else ee_pos_world
        force = ref.contact_force_n + self._force_command_offset if contact_force_n is None else contact_force_n
        ref = dataclasses.replace(ref, ee_pos=ee, contact_force_n=np.maximum(force, 0.0))
        target = self.teacher.action(qpos[:, :N_ROBOT_QPOS], self._palm_force, ref, qpos[:, N_ROBOT_QPOS:])
        return (target - self.sim.default_joint_pos) / self.cfg.action_scale

    def teacher_follows(self, actions: np.ndarray, ids: np.ndarray) -> None:
        """Environments ``ids`` execute ``actions`` instead of the teacher's last action: its integrators follow
        (``PrivilegedTeacher.follow``), so its next label continues from what was done."""
        self.teacher.follow(self.sim.default_joint_pos + self.cfg.action_scale * np.asarray(actions), ids)

    def expert_action(self, with_torque: bool) -> np.ndarray:
        """The TO's own command for the next control period, as an action: the reference joint positions and, with
        ``with_torque``, the TO torques turned into a set-point shift ``u / kp`` (nominal gains), which a PD at the
        reference pose turns back into ``u``. Used to warm-start the actor by imitation (``training.py``)."""
        ref = self.library.sample(self._trajectory, self._t + CONTROL_DT_S)
        target = ref.joint_pos + (ref.joint_torque / self._kp0 if with_torque else 0.0)
        return (target - self.sim.default_joint_pos) / self.cfg.action_scale

    def _reward_inputs(self, s: Sensing, ref: ReferenceSample) -> RewardInputs:
        ref_rot = quat_to_matrix(ref.base_quat)
        return RewardInputs(
            joint_pos=s.joint_pos, ref_joint_pos=ref.joint_pos,
            base_pos=s.base_pos, ref_base_pos=ref.base_pos,
            base_ori_error=orientation_error(ref.base_quat, s.base_quat),
            base_lin_vel=s.base_lin_vel_local,
            ref_base_lin_vel=np.einsum("nji,nj->ni", ref_rot, ref.base_lin_vel_world),
            base_ang_vel=s.base_ang_vel_local, ref_base_ang_vel=ref.base_ang_vel_local,
            ee_pos=s.ee_pos.reshape(self.num_envs, -1), ref_ee_pos=ref.ee_pos.reshape(self.num_envs, -1),
            arm_torque=s.arm_torque, ref_arm_torque=ref.arm_torque,
            contact_force=s.palm_force, ref_contact_force=ref.contact_force_n,
            action=self._actions[0], action_prev=self._actions[1], action_prev2=self._actions[2],
            joint_torque=s.joint_torque, torque_limit=self._torque_limit,
            joint_acc=(s.joint_vel - self._prev_joint_vel) / CONTROL_DT_S,
        )

    def close(self) -> None:
        self.sim.close()
