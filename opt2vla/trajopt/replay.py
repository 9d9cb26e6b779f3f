"""Open-loop replay of a TO trajectory in MuJoCo: a check of how the reference library and the simulator agree.

The PD set-points follow the TO joint positions, shifted by ``u_TO / kp`` so that the PD torque equals the TO torque
when the joints are on their reference (torque feedforward through the set-point, as a controller at 200 Hz
would). No feedback on forces: what the palms measure is what the TO motion and torques produce in MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from opt2vla.robot import model as robot
from opt2vla.robot.pinocchio_model import pin_to_mj_q
from opt2vla.sim.batched import CONTROL_DT_S, N_ROBOT_QPOS, SUBSTEPS, face_contact_force, face_signs
from opt2vla.skills import get_skill
from opt2vla.trajopt.solve import Trajectory


@dataclass(frozen=True)
class Replay:
    t_s: np.ndarray  # (T,) control-rate times
    palm_force_n: np.ndarray  # (T, 2) measured in MuJoCo
    palm_force_ref_n: np.ndarray  # (T, 2) prescribed by the TO
    palm_pos: np.ndarray  # (T, 2, 3)
    base_height_m: np.ndarray  # (T,)
    model: mujoco.MjModel
    data: mujoco.MjData  # the final state


def replay(skill: str, scene, trajectory: Trajectory) -> Replay:
    model = get_skill(skill).make_model(scene)
    data = mujoco.MjData(model)
    q_mj = np.array([pin_to_mj_q(q) for q in trajectory.q])
    data.qpos[:N_ROBOT_QPOS] = q_mj[0]
    mujoco.mj_forward(model, data)
    kp = model.actuator_gainprm[:, 0]
    palm_sensors = [model.sensor(robot.palm_force_sensor_name(s)) for s in ("left", "right")]
    signs = face_signs(get_skill(skill))
    times = np.arange(0.0, trajectory.t_s[-1], CONTROL_DT_S)
    forces, refs, palms, heights = [], [], [], []
    for t in times:
        joints = np.array([np.interp(t, trajectory.t_s, q_mj[:, 7 + j]) for j in range(model.nu)])
        torque = np.array([np.interp(t, trajectory.t_s, trajectory.u[:, j]) for j in range(model.nu)])
        data.ctrl[:] = joints + torque / kp
        for _ in range(SUBSTEPS):
            mujoco.mj_step(model, data)
        forces.append([face_contact_force(robot.palm_contact_slots(data.sensordata[s.adr[0]: s.adr[0] + s.dim[0]]),
                                          sign * data.site(f"{side}_palm").xmat.reshape(3, 3)[:, 2])[0]
                       for s, sign, side in zip(palm_sensors, signs, ("left", "right"), strict=True)])
        refs.append([np.interp(t, trajectory.t_s, trajectory.hand_force_ref_n[:, i]) for i in range(2)])
        palms.append([data.site(f"{s}_palm").xpos.copy() for s in ("left", "right")])
        heights.append(data.qpos[2])
    return Replay(times, np.array(forces), np.array(refs), np.array(palms), np.array(heights), model, data)
