"""The G1 as Crocoddyl sees it: state, floating-base actuation, end-effector frames and the default state."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import crocoddyl
import numpy as np
import pinocchio as pin

from opt2vla.robot import g1_constants as g1
from opt2vla.robot.model import default_qpos
from opt2vla.robot.pinocchio_model import build_pinocchio_model, mj_to_pin_q


@dataclass(frozen=True)
class TrajOptRobot:
    model: pin.Model
    state: crocoddyl.StateMultibody
    actuation: crocoddyl.ActuationModelFloatingBase
    palm_frames: dict[str, int]
    hand_back_frames: dict[str, int]
    foot_frames: dict[str, int]
    x0: np.ndarray
    torque_limits: np.ndarray

    @property
    def nu(self) -> int:
        return self.actuation.nu

    def carrying(self, mass_kg: float) -> TrajOptRobot:
        """The robot holding a rigidly grasped object of ``mass_kg`` between its palms: half the mass is added at
        each palm (same state, so the knots of one problem may mix the two)."""
        return _carrying(round(float(mass_kg), 6)) if mass_kg > 0 else self

    def hand_frame(self, side: str, face: str) -> int:
        """Frame id of a hand's ``palm`` or ``back`` face."""
        return (self.palm_frames if face == "palm" else self.hand_back_frames)[side]

    def frame_placements(self, q: np.ndarray) -> dict[str, pin.SE3]:
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, q)
        frames = {**{f"{s}_palm": i for s, i in self.palm_frames.items()},
                  **{f"{s}_back": i for s, i in self.hand_back_frames.items()},
                  **{f"{s}_foot": i for s, i in self.foot_frames.items()}}
        return {name: data.oMf[i].copy() for name, i in frames.items()}


@functools.cache
def trajopt_robot() -> TrajOptRobot:
    return _robot(build_pinocchio_model())


@functools.cache
def _carrying(mass_kg: float) -> TrajOptRobot:
    model = build_pinocchio_model().copy()
    for side in g1.HANDS:
        frame = model.frames[model.getFrameId(f"{side}_palm")]
        point_mass = pin.Inertia(mass_kg / 2, frame.placement.translation, np.zeros((3, 3)))
        model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + point_mass
    return _robot(model)


def _robot(model: pin.Model) -> TrajOptRobot:
    state = crocoddyl.StateMultibody(model)
    actuation = crocoddyl.ActuationModelFloatingBase(state)
    q0 = mj_to_pin_q(default_qpos())
    x0 = np.concatenate([q0, np.zeros(model.nv)])
    return TrajOptRobot(
        model=model,
        state=state,
        actuation=actuation,
        palm_frames={s: model.getFrameId(f"{s}_palm") for s in g1.HANDS},
        hand_back_frames={s: model.getFrameId(f"{s}_hand_back") for s in g1.HANDS},
        foot_frames={s: model.getFrameId(f"{s}_foot") for s in g1.FEET},
        x0=x0,
        torque_limits=np.asarray(model.effortLimit[6:]),
    )
