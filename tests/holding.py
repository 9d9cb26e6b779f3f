"""Test helper: PD set-points that hold a pose against gravity. The arms' PD is compliant (12 Hz,
``opt2vla/robot/g1_constants.py``): at the bare pose set-point gravity sags an unloaded hand (an estimated ~6 cm),
onto the tables of the scenes. Tests about the scene's layout or the force sensing hold the pose with the arms'
gravity torque (and, optionally, a load at a palm) added to the set-points, as a gravity feedforward would."""

import mujoco
import numpy as np

from opt2vla.robot import g1_constants as g1


def holding_set_points(model: mujoco.MjModel, data: mujoco.MjData, palm_load_n: dict[str, float] | None = None
                       ) -> np.ndarray:
    """One set-point per actuator: the joint's position in ``data`` plus, on the arm joints, ``g(q) / kp`` and the
    torque that carries ``palm_load_n[side]`` newtons pressing down on that palm (``data`` at rest)."""
    mujoco.mj_forward(model, data)
    torque = data.qfrc_bias - data.qfrc_gravcomp  # at rest: the gravity torque no body's gravcomp carries
    for side, load_n in (palm_load_n or {}).items():
        jac = np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jac, None, model.site(f"{side}_palm").id)
        torque += jac.T @ np.array([0.0, 0.0, load_n])
    ctrl = np.empty(model.nu)
    for i in range(model.nu):
        joint = model.actuator_trnid[i, 0]
        kp = model.actuator_gainprm[i, 0]  # 0 where a test made the actuator passive: it holds nothing
        arm = g1.joint_group(model.joint(joint).name) == "arms" and kp > 0
        extra = torque[model.jnt_dofadr[joint]] / kp if arm else 0.0
        ctrl[i] = data.qpos[model.jnt_qposadr[joint]] + extra
    return ctrl
