"""A skill trajectory as a Crocoddyl shooting problem, composed phase by phase.

Each knot is an Euler-integrated ``DifferentialActionModelContactFwdDynamics``: floating-base dynamics with rigid
6D foot contacts and the phase's hand contacts, costs for palm targets, the prescribed hand forces, friction and
wrench cones, joint limits and posture/torque regularization; torque limits are box constraints of the solver.

A hand contact constrains the hand face along the surface normal (a world axis) and leaves it free in the tangent
plane (holding against a wall, squeezing a box), or, where the face slides on a surface with friction (wiping), holds
it on its path in all three axes so that the tangential force is the plan's: Coulomb drag ``mu f_n`` against the
path's velocity (:meth:`HandContact.force_at`). A moving contact (pushing a box along the normal, a stroke) follows
its path through Baumgarte stabilization. A grasped box is carried as mass added at the
palms (``Phase.carried_mass_kg``), so the hands bear its weight while the normal contacts squeeze it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import crocoddyl
import numpy as np
import pinocchio as pin

from opt2vla.friction import coulomb_drag
from opt2vla.trajopt.robot import TrajOptRobot
from schemas.trajopt import TrajOptConfig

PositionPath = Callable[[float], np.ndarray]
"""Maps time within the phase (s) to a world position (m)."""
RotationPath = Callable[[float], np.ndarray]
"""Maps time within the phase (s) to a world orientation (3x3)."""
FOOT_HALF_SIZE_M = (0.06, 0.025)  # conservative support rectangle around the ankle (spheres at -5/+12 cm, +-2.5 cm)
DIFFERENCE_STEP_S = 1e-3


@dataclass(frozen=True)
class HandContact:
    """A hand in contact: the normal force the surface exerts on the hand face (world frame, N), the surface normal
    (the direction of the normal force on the hand), and a linear force ramp from ``ramp_from_n`` over ``ramp_s`` at
    the start of the phase. The contact holds the face at its path's position along the normal (Baumgarte
    stabilization), so a moving path (pushing) drags the contact along. With ``sliding_friction`` (Coulomb's mu of
    the face on the surface) the contact holds the face on its path in three axes and the surface adds the drag of
    the slide, ``mu f_n`` against the path's velocity."""

    force_n: np.ndarray
    axis: np.ndarray
    face: str = "palm"  # the hand face in contact: "palm" or "back"
    ramp_s: float = 0.0
    ramp_from_n: np.ndarray | None = None
    sliding_friction: float = 0.0

    def normal_force_at(self, t: float) -> np.ndarray:
        if self.ramp_s <= 0.0 or t >= self.ramp_s:
            return np.asarray(self.force_n, dtype=float)
        start = np.zeros(3) if self.ramp_from_n is None else np.asarray(self.ramp_from_n, dtype=float)
        return start + (np.asarray(self.force_n) - start) * (t / self.ramp_s)

    def force_at(self, t: float, path: PositionPath) -> np.ndarray:
        """The whole force on the face at ``t`` (world, N): the normal force plus the drag of sliding along
        ``path`` (the face's path in this phase)."""
        normal = self.normal_force_at(t)
        if not self.sliding_friction:
            return normal
        velocity = (path(t + DIFFERENCE_STEP_S) - path(t - DIFFERENCE_STEP_S)) / (2 * DIFFERENCE_STEP_S)
        return normal + coulomb_drag(self.sliding_friction, float(self.axis @ normal), velocity, self.axis)

    @property
    def dimension(self) -> int:
        """The contact's force dimension: 3 where the face slides with friction, else 1 (the normal)."""
        return 3 if self.sliding_friction else 1


@dataclass(frozen=True)
class Phase:
    """A segment of a skill: hand-face targets per hand, optional orientations, and active hand contacts. A hand's
    path and orientation refer to its ``hand_faces`` entry (default: the palm)."""

    name: str
    duration_s: float
    hand_paths: dict[str, PositionPath]
    hand_rotations: dict[str, RotationPath] = field(default_factory=dict)
    contacts: dict[str, HandContact] = field(default_factory=dict)
    hand_faces: dict[str, str] = field(default_factory=dict)
    carried_mass_kg: float = 0.0

    def face(self, side: str) -> str:
        return self.hand_faces.get(side, "palm")


def _rotation_to_axis(axis: np.ndarray) -> np.ndarray:
    """A rotation taking z to ``axis``: the half turn about their bisector, ``2 n n^T - I``. It is symmetric on
    purpose: Crocoddyl's ContactModel1D projects the contact Jacobian with the transpose of its rotation but the
    Baumgarte position error with the rotation itself, so any non-symmetric choice mirrors the contact reference
    (a hand sent to y = 0.12 settled at y = -0.12)."""
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    if axis[2] < -0.999:
        return np.diag([1.0, -1.0, -1.0])
    n = (np.array([0.0, 0.0, 1.0]) + axis) / np.linalg.norm(np.array([0.0, 0.0, 1.0]) + axis)
    return 2.0 * np.outer(n, n) - np.eye(3)


def _baumgarte_reference(path: PositionPath, t: float, gains: np.ndarray, h: float = DIFFERENCE_STEP_S) -> np.ndarray:
    """The contact reference that makes a face follow a moving ``path`` exactly. Crocoddyl's contact holds the
    face's acceleration at ``-Kp (x - ref) - Kd v``, which lags a moving reference by ``Kd v / Kp`` (4.6 cm on the
    shelf push); with ``ref = r + (Kd r' + r'') / Kp`` the path ``x = r`` itself satisfies it (``r'``, ``r''`` by
    central differences). A still path is its own reference."""
    kp, kd = gains
    velocity = (path(t + h) - path(t - h)) / (2 * h)
    acceleration = (path(t + h) - 2 * path(t) + path(t - h)) / h**2
    return path(t) + (kd * velocity + acceleration) / kp


class ProblemBuilder:
    def __init__(self, robot: TrajOptRobot, config: TrajOptConfig):
        self.robot = robot
        self.config = config
        self.w = config.weights
        placements = robot.frame_placements(robot.x0[: robot.model.nq])
        self.foot_placements = {s: placements[f"{s}_foot"] for s in robot.foot_frames}
        self.u_limits = robot.torque_limits
        self.com0 = pin.centerOfMass(robot.model, robot.model.createData(), robot.x0[: robot.model.nq])

    # contacts --------------------------------------------------------------------------------------------------
    def _contacts(self, r: TrajOptRobot, phase: Phase, t: float) -> crocoddyl.ContactModelMultiple:
        nu = r.nu
        contacts = crocoddyl.ContactModelMultiple(r.state, nu)
        for side, frame in r.foot_frames.items():
            foot = crocoddyl.ContactModel6D(r.state, frame, self.foot_placements[side],
                                            pin.LOCAL_WORLD_ALIGNED, nu, np.array([0.0, 30.0]))
            contacts.addContact(f"{side}_foot", foot)
        for side, contact in phase.contacts.items():
            frame = r.hand_frame(side, contact.face)
            gains = np.array(self.config.contact_gains)
            target = _baumgarte_reference(phase.hand_paths[side], t, gains)
            if contact.dimension == 3:
                model = crocoddyl.ContactModel3D(r.state, frame, target, pin.LOCAL_WORLD_ALIGNED, nu, gains)
            else:
                model = crocoddyl.ContactModel1D(r.state, frame, float(contact.axis @ target),
                                                 pin.LOCAL_WORLD_ALIGNED, _rotation_to_axis(contact.axis), nu, gains)
            contacts.addContact(f"{side}_palm", model)
        return contacts

    # costs -----------------------------------------------------------------------------------------------------
    def _posture_activation(self, terminal: bool) -> crocoddyl.ActivationModelWeightedQuad:
        """Posture towards the default state; at the terminal knot the velocities weigh more (end at rest)."""
        nv = self.robot.model.nv
        weights = np.ones(2 * nv) * self.w.state
        weights[0:3] = 0.0  # base position: free, the feet anchor the robot
        weights[3:6] = self.w.base_orientation
        weights[nv:] = self.w.velocity * (self.w.terminal_velocity if terminal else 1.0)
        return crocoddyl.ActivationModelWeightedQuad(weights)

    def _costs(self, r: TrajOptRobot, phase: Phase, t: float, terminal: bool) -> crocoddyl.CostModelSum:
        nu, w = r.nu, self.w
        costs = crocoddyl.CostModelSum(r.state, nu)
        costs.addCost("posture", crocoddyl.CostModelResidual(
            r.state, self._posture_activation(terminal), crocoddyl.ResidualModelState(r.state, r.x0, nu)), 1.0)
        if not terminal:
            costs.addCost("torque", crocoddyl.CostModelResidual(
                r.state, crocoddyl.ActivationModelWeightedQuad(1.0 / self.u_limits**2),
                crocoddyl.ResidualModelControl(r.state, nu)), w.torque)
        costs.addCost("joint_limits", self._joint_limit_cost(r), w.joint_limits)
        costs.addCost("com", crocoddyl.CostModelResidual(
            r.state, crocoddyl.ActivationModelWeightedQuad(np.array([1.0, 1.0, 0.0])),
            crocoddyl.ResidualModelCoMPosition(r.state, self.com0, nu)), w.com)
        for side in r.palm_frames:
            frame = r.hand_frame(side, phase.face(side))
            costs.addCost(f"{side}_palm_position", crocoddyl.CostModelResidual(
                r.state, crocoddyl.ResidualModelFrameTranslation(r.state, frame, phase.hand_paths[side](t), nu)),
                w.hand_position)
            if side in phase.hand_rotations:
                costs.addCost(f"{side}_palm_orientation", crocoddyl.CostModelResidual(
                    r.state, crocoddyl.ResidualModelFrameRotation(r.state, frame, phase.hand_rotations[side](t), nu)),
                    w.hand_orientation)
        if terminal:
            return costs
        for side, contact in phase.contacts.items():
            self._add_contact_force_costs(r, costs, side, contact, contact.force_at(t, phase.hand_paths[side]))
        for side, frame in r.foot_frames.items():
            cone = crocoddyl.WrenchCone(np.eye(3), self.config.foot_friction, np.array(FOOT_HALF_SIZE_M) * 2, 4, True,
                                        self.config.min_foot_normal_force_n)
            costs.addCost(f"{side}_foot_wrench_cone", crocoddyl.CostModelResidual(
                r.state, crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(cone.lb, cone.ub)),
                crocoddyl.ResidualModelContactWrenchCone(r.state, frame, cone, nu)), w.friction_cone)
        return costs

    def _add_contact_force_costs(self, r: TrajOptRobot, costs: crocoddyl.CostModelSum, side: str,
                                 contact: HandContact, force_n: np.ndarray) -> None:
        """The prescribed force: the whole 3-vector of a sliding contact (world-aligned), the normal of a 1-D one
        (whose force is along the z of its rotated frame)."""
        linear = force_n if contact.dimension == 3 else np.array([0.0, 0.0, float(contact.axis @ force_n)])
        residual = crocoddyl.ResidualModelContactForce(r.state, r.hand_frame(side, contact.face),
                                                       pin.Force(linear, np.zeros(3)), contact.dimension, r.nu)
        costs.addCost(f"{side}_palm_force", crocoddyl.CostModelResidual(r.state, residual), self.w.contact_force)

    @staticmethod
    def _joint_limit_cost(r: TrajOptRobot) -> crocoddyl.CostModelResidual:
        nv = r.model.nv
        big = 1e9
        lb = np.concatenate([-big * np.ones(6), r.model.lowerPositionLimit[7:], -big * np.ones(nv)])
        ub = np.concatenate([big * np.ones(6), r.model.upperPositionLimit[7:], big * np.ones(nv)])
        neutral = np.concatenate([pin.neutral(r.model), np.zeros(nv)])
        return crocoddyl.CostModelResidual(
            r.state, crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(lb, ub, 0.98)),
            crocoddyl.ResidualModelState(r.state, neutral, r.nu))

    # knots -----------------------------------------------------------------------------------------------------
    def knot(self, phase: Phase, t: float, terminal: bool = False) -> crocoddyl.IntegratedActionModelEuler:
        r = self.robot.carrying(phase.carried_mass_kg)
        dam = crocoddyl.DifferentialActionModelContactFwdDynamics(
            r.state, r.actuation, self._contacts(r, phase, t), self._costs(r, phase, t, terminal), 0.0, True)
        dam.u_lb, dam.u_ub = -self.u_limits, self.u_limits
        return crocoddyl.IntegratedActionModelEuler(dam, 0.0 if terminal else self.config.knot_dt_s)

    def build(self, phases: list[Phase]) -> tuple[crocoddyl.ShootingProblem, list[tuple[str, float]]]:
        """The shooting problem and, per knot, (phase name, time from the start)."""
        dt = self.config.knot_dt_s
        running, labels, t0 = [], [], 0.0
        for phase in phases:
            n = max(1, round(phase.duration_s / dt))
            for k in range(n):
                running.append(self.knot(phase, k * dt))
                labels.append((phase.name, t0 + k * dt))
            t0 += n * dt
        last = phases[-1]
        terminal = self.knot(last, last.duration_s, terminal=True)
        labels.append((last.name, t0))
        problem = crocoddyl.ShootingProblem(self.robot.x0, running, terminal)
        problem.nthreads = 1
        return problem, labels
