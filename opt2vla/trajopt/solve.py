"""Solve a skill plan, extract the trajectory, and judge it.

Warm starts: the trajectories of one scene differ only in the prescribed force, so the library solves them in
order of force, each initialized from the previous solution (continuation); the first starts from the default
state held still with feet-only static torques.

The continuation is made exact for the dynamics by :func:`retarget_forces`: with the feet and hands in rigid
contact, adding ``-J_h^T df - J_f^T df_f`` to the torques (``df_f`` chosen so that the floating base feels no
extra wrench) leaves every acceleration unchanged and shifts the hand forces by exactly ``df``: from the previous
solution's to the new prescribed ones (normal force and drag). The warm start is
then a feasible trajectory with the new forces, and the solver only trades off posture and torque.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import crocoddyl
import numpy as np
import pinocchio as pin

from opt2vla.trajopt.problem import Phase, ProblemBuilder
from opt2vla.trajopt.robot import TrajOptRobot
from schemas.trajopt import TrajOptConfig

EE_FRAMES = ("left_palm", "right_palm", "left_foot", "right_foot")
GRAVITY_M_S2 = 9.81
FRICTION_TOLERANCE_N = 0.01  # the cone barrier lets forces touch the cone's surface to within solver precision
DRAG_TOLERANCE = 0.1
"""A sliding face's tangential force may differ from the Coulomb drag ``mu f_n`` against its slip by this fraction of
``mu f_n`` (judged where the face slides faster than :data:`DRAG_JUDGED_SPEED_M_S`)."""
DRAG_JUDGED_SPEED_M_S = 0.03
CONTACT_GAP_TOLERANCE_M = 0.002
"""A hand may be prescribed a force only while its face is this close to the contact surface (along the normal)."""
HANDS = ("left", "right")


@dataclass
class Trajectory:
    """A solved trajectory, one entry per knot (N + 1 states, N controls; the last control repeats)."""

    t_s: np.ndarray  # (K,)
    phase: list[str]  # (K,)
    q: np.ndarray  # (K, nq) Pinocchio layout
    v: np.ndarray  # (K, nv)
    u: np.ndarray  # (K, 29)
    hand_force_n: np.ndarray  # (K, 2, 3) force on each hand's contact face, world frame (0 without contact)
    hand_normal_force_n: np.ndarray  # (K, 2) its component along the contact normal
    hand_force_ref_n: np.ndarray  # (K, 2) prescribed normal force
    hand_in_contact: np.ndarray  # (K, 2) bool
    foot_wrench: np.ndarray  # (K, 2, 6) world-aligned contact wrench at each foot
    ee_pos: np.ndarray  # (K, 4, 3) left palm, right palm, left foot, right foot
    solve_s: float = 0.0
    iterations: int = 0
    converged: bool = False
    cost: float = 0.0
    verdict: dict = field(default_factory=dict)

    @property
    def warm_start(self) -> tuple[list[np.ndarray], list[np.ndarray]]:
        xs = [np.concatenate([q, v]) for q, v in zip(self.q, self.v, strict=True)]
        return xs, list(self.u[:-1])


def solve_plan(robot: TrajOptRobot, config: TrajOptConfig, phases: list[Phase],
               warm: Trajectory | None = None) -> Trajectory:
    problem, labels = ProblemBuilder(robot, config).build(phases)
    if warm is not None and len(warm.t_s) == problem.T + 1:
        xs, us = warm.warm_start
        us = retarget_forces(robot, warm, reference_forces(labels, phases), phases, labels)
    else:
        model0 = problem.runningModels[0]
        u0 = model0.quasiStatic(model0.createData(), robot.x0)
        xs, us = [robot.x0] * (problem.T + 1), [u0] * problem.T
    solver = crocoddyl.SolverBoxFDDP(problem)
    solver.th_stop = config.convergence_tolerance
    start = time.perf_counter()
    converged = solver.solve(xs, us, config.max_iterations, warm is not None, 1e-9)
    elapsed = time.perf_counter() - start
    problem.calc(solver.xs, solver.us)  # the datas hold the solver's last line-search trial, not its solution
    trajectory = _extract(robot, problem, solver, labels, phases)
    trajectory.solve_s, trajectory.iterations = elapsed, int(solver.iter)
    trajectory.converged, trajectory.cost = bool(converged), float(solver.cost)
    trajectory.verdict = judge(robot, config, trajectory, phases)
    return trajectory


def _phase_times(labels: list[tuple[str, float]]) -> list[tuple[str, float]]:
    starts: dict[str, float] = {}
    for name, t in labels:
        starts.setdefault(name, t)
    return [(name, t - starts[name]) for name, t in labels]


def reference_forces(labels: list[tuple[str, float]], phases: list[Phase]) -> np.ndarray:
    """Prescribed force per knot and hand (K, 2, 3), world frame: the normal force and a sliding face's drag."""
    by_name = {p.name: p for p in phases}
    ref = np.zeros((len(labels), 2, 3))
    for k, (name, t) in enumerate(_phase_times(labels)):
        phase = by_name[name]
        for i, side in enumerate(HANDS):
            contact = phase.contacts.get(side)
            if contact is not None:
                ref[k, i] = contact.force_at(t, phase.hand_paths[side])
    return ref


def _normal_components(forces: np.ndarray, labels: list[tuple[str, float]], phases: list[Phase]) -> np.ndarray:
    """(K, 2): the component of ``forces`` (K, 2, 3) along each knot's contact normal (0 without contact)."""
    by_name = {p.name: p for p in phases}
    out = np.zeros(forces.shape[:2])
    for k, (name, _) in enumerate(labels):
        for i, side in enumerate(HANDS):
            contact = by_name[name].contacts.get(side)
            if contact is not None:
                out[k, i] = float(np.asarray(contact.axis) @ forces[k, i])
    return out


def retarget_forces(robot: TrajOptRobot, warm: Trajectory, new_ref: np.ndarray, phases: list[Phase],
                    labels: list[tuple[str, float]]) -> list[np.ndarray]:
    """Torques that realize ``warm``'s motion with the hand forces moved from ``warm``'s to ``new_ref`` (K, 2, 3)
    (see the module doc)."""
    by_name = {p.name: p for p in phases}
    model = robot.model
    data = model.createData()
    us = [u.copy() for u in warm.u[:-1]]
    for k, (name, _) in enumerate(labels[:-1]):
        phase = by_name[name]
        delta = new_ref[k] - warm.hand_force_n[k]
        if not phase.contacts or not np.any(delta):
            continue
        r = robot.carrying(phase.carried_mass_kg)
        pin.computeJointJacobians(r.model, data, warm.q[k])
        pin.updateFramePlacements(r.model, data)
        generalized = np.zeros(model.nv)
        for i, side in enumerate(HANDS):
            contact = phase.contacts.get(side)
            if contact is None:
                continue
            jac = pin.getFrameJacobian(r.model, data, r.hand_frame(side, contact.face), pin.LOCAL_WORLD_ALIGNED)
            generalized += jac[:3].T @ delta[i]
        feet = np.vstack([pin.getFrameJacobian(r.model, data, f, pin.LOCAL_WORLD_ALIGNED)
                          for f in r.foot_frames.values()])
        foot_delta = np.linalg.lstsq(feet[:, :6].T, -generalized[:6], rcond=None)[0]
        generalized += feet.T @ foot_delta
        us[k] = us[k] - generalized[6:]
    return us


def _extract(robot: TrajOptRobot, problem: crocoddyl.ShootingProblem, solver: crocoddyl.SolverBoxFDDP,
             labels: list[tuple[str, float]], phases: list[Phase]) -> Trajectory:
    nq = robot.model.nq
    xs, us = np.array(solver.xs), np.array(solver.us)
    n = len(xs)
    hand_force = np.zeros((n, 2, 3))
    in_contact = np.zeros((n, 2), dtype=bool)
    foot = np.zeros((n, 2, 6))
    by_name = {p.name: p for p in phases}
    for k, data in enumerate(problem.runningDatas):
        contacts = data.differential.multibody.contacts.contacts.todict()
        phase = by_name[labels[k][0]]
        for i, side in enumerate(HANDS):
            key = f"{side}_palm"
            if key in contacts:
                in_contact[k, i] = True
                contact = phase.contacts[side]
                linear = np.asarray(contacts[key].f.linear)
                # a 3-D contact's force is world-aligned; a 1-D one's is along z of its rotated frame: the normal
                hand_force[k, i] = linear if contact.dimension == 3 else linear[2] * np.asarray(contact.axis)
        for i, side in enumerate(HANDS):
            foot[k, i] = contacts[f"{side}_foot"].f.vector
    hand_force[-1], in_contact[-1], foot[-1] = hand_force[-2], in_contact[-2], foot[-2]
    hand_ref = _normal_components(reference_forces(labels, phases), labels, phases)
    hand_ref[-1] = hand_ref[-2]
    pin_data = robot.model.createData()
    ee = np.zeros((n, 4, 3))
    frame_ids = [robot.model.getFrameId(f) for f in EE_FRAMES]
    for k, x in enumerate(xs):
        pin.framesForwardKinematics(robot.model, pin_data, x[:nq])
        ee[k] = [pin_data.oMf[f].translation for f in frame_ids]
    return Trajectory(
        t_s=np.array([t for _, t in labels]),
        phase=[name for name, _ in labels],
        q=xs[:, :nq],
        v=xs[:, nq:],
        u=np.vstack([us, us[-1:]]),
        hand_force_n=hand_force,
        hand_normal_force_n=_normal_components(hand_force, labels, phases),
        hand_force_ref_n=hand_ref,
        hand_in_contact=in_contact,
        foot_wrench=foot,
        ee_pos=ee,
    )


def knot_dynamics_residual(robot: TrajOptRobot, traj: Trajectory, phases: list[Phase]) -> float:
    """The largest violation (N or N m) of the rigid-body dynamics by the stored knots, computed independently of
    the solver: at every knot, Pinocchio's inverse dynamics at the Euler step's acceleration ``(v[k+1] - v[k]) /
    dt`` against the torques ``S^T u`` plus ``J^T`` of the stored foot wrenches and hand forces (world-aligned; the
    carried box's mass on the palms, as the phase plans it). A wrong convention anywhere in what is stored (the
    quaternion order, a force's frame or sign) shows here, where the solver's own gap is zero by construction."""
    by_name = {p.name: p for p in phases}
    worst = 0.0
    for k in range(len(traj.t_s) - 1):
        phase = by_name[traj.phase[k]]
        r = robot.carrying(phase.carried_mass_kg)
        model, data = r.model, r.model.createData()
        q, v = traj.q[k], traj.v[k]
        acceleration = (traj.v[k + 1] - v) / (traj.t_s[k + 1] - traj.t_s[k])
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        generalized = np.concatenate([np.zeros(6), traj.u[k]])
        for i, frame in enumerate(r.foot_frames.values()):
            generalized += pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED).T @ traj.foot_wrench[k, i]
        for i, side in enumerate(HANDS):
            contact = phase.contacts.get(side)
            if contact is not None:
                jac = pin.getFrameJacobian(model, data, r.hand_frame(side, contact.face), pin.LOCAL_WORLD_ALIGNED)
                generalized += jac[:3].T @ traj.hand_force_n[k, i]
        worst = max(worst, float(np.abs(pin.rnea(model, data, q, v, acceleration) - generalized).max()))
    return worst


def judge(robot: TrajOptRobot, config: TrajOptConfig, traj: Trajectory, phases: list[Phase],
          max_force_error_n: float = 0.5) -> dict:
    """The validation verdict: solver convergence, the stored knots' dynamics residual, friction (feet; grip of a
    carried box) and torque margins, force error, a sliding face's drag, joint limits; ``valid`` and, when invalid,
    the ``reason``."""
    residual = knot_dynamics_residual(robot, traj, phases)
    torque_margin = float(1.0 - np.abs(traj.u / robot.torque_limits).max())
    q_joints = traj.q[:, 7:]
    lo, hi = robot.model.lowerPositionLimit[7:], robot.model.upperPositionLimit[7:]
    joint_margin = float(np.minimum(q_joints - lo, hi - q_joints).min())
    normal = traj.foot_wrench[:, :, 2]
    tangential = np.linalg.norm(traj.foot_wrench[:, :, :2], axis=-1)
    foot_friction_margin = float((config.foot_friction * normal - tangential).min())
    grip_margin = _grip_friction_margin_n(config, traj, phases)
    contact_gap = max_contact_gap_m(robot, traj, phases)
    contact = traj.hand_in_contact
    force_error = (float(np.abs(traj.hand_normal_force_n - traj.hand_force_ref_n)[contact].max())
                   if contact.any() else 0.0)
    drag_error = max_drag_error(traj, phases)
    verdict = {
        "converged": traj.converged,
        "dynamics_residual": residual,
        "torque_margin": torque_margin,
        "joint_limit_margin_rad": joint_margin,
        "foot_friction_margin_n": foot_friction_margin,
        "min_foot_normal_force_n": float(normal.min()),
        "grip_friction_margin_n": grip_margin,
        "max_contact_gap_m": contact_gap,
        "max_hand_force_error_n": force_error,
        "max_drag_error": drag_error,
    }
    checks = {
        "not converged": traj.converged,
        "dynamics residual above 1e-6": residual <= 1e-6,
        "torque limit exceeded": torque_margin >= -1e-9,
        "joint limit exceeded": joint_margin >= -1e-3,
        "foot slips or lifts (friction cone)": foot_friction_margin >= -FRICTION_TOLERANCE_N and normal.min() > 0.0,
        f"grip cannot carry the box with a {config.grip_margin - 1:.0%} friction margin": (
            grip_margin >= -FRICTION_TOLERANCE_N),
        f"force prescribed off the surface (gap above {CONTACT_GAP_TOLERANCE_M * 1000:.0f} mm)":
            contact_gap <= CONTACT_GAP_TOLERANCE_M,
        f"hand force error above {max_force_error_n} N": force_error <= max_force_error_n,
        f"sliding drag off mu f_n by more than {DRAG_TOLERANCE:.0%}": drag_error <= DRAG_TOLERANCE,
    }
    failed = [reason for reason, ok in checks.items() if not ok]
    verdict["valid"] = not failed
    verdict["reason"] = "; ".join(failed)
    return verdict


def max_drag_error(traj: Trajectory, phases: list[Phase]) -> float:
    """Largest ``|f_t + mu f_n v / |v||`` over ``mu f_n``: how far a sliding face's tangential force (K, 2, 3 world)
    is from Coulomb drag against the face's measured slip velocity, over the knots where a face with
    ``sliding_friction`` presses (``f_n`` > 1 N) and slides faster than :data:`DRAG_JUDGED_SPEED_M_S` (0 where
    none does). The slip velocity is the face's, differenced from the knots, not the plan's path."""
    by_name = {p.name: p for p in phases}
    worst = 0.0
    for i, side in enumerate(HANDS):
        velocity = np.gradient(traj.ee_pos[:, i], traj.t_s, axis=0)
        for k, name in enumerate(traj.phase[:-1]):
            contact = by_name[name].contacts.get(side)
            if contact is None or not contact.sliding_friction:
                continue
            axis = np.asarray(contact.axis, dtype=float)
            slip = velocity[k] - (velocity[k] @ axis) * axis
            normal = float(axis @ traj.hand_force_n[k, i])
            speed = float(np.linalg.norm(slip))
            if normal <= 1.0 or speed < DRAG_JUDGED_SPEED_M_S:
                continue
            tangential = traj.hand_force_n[k, i] - normal * axis
            coulomb = -contact.sliding_friction * normal * slip / speed
            worst = max(worst, float(np.linalg.norm(tangential - coulomb)) / (contact.sliding_friction * normal))
    return worst


def _grip_friction_margin_n(config: TrajOptConfig, traj: Trajectory, phases: list[Phase]) -> float:
    """Least margin (N) of a carried box's grip: each palm's friction ``mu f_n`` against ``grip_margin`` times half
    the force that accelerates the box and holds it against gravity, ``m (a - g)``, in the face plane (the box's
    acceleration is the palms' midpoint's; the faces are normal to y). Infinite when nothing is carried."""
    carried = {p.name: p.carried_mass_kg for p in phases}
    mass = np.array([carried[name] for name in traj.phase])
    if not mass.any():
        return float("inf")
    middle = traj.ee_pos[:, :2].mean(axis=1)
    acceleration = np.gradient(np.gradient(middle, traj.t_s, axis=0), traj.t_s, axis=0)
    acceleration[:, 2] += GRAVITY_M_S2
    in_face_plane = np.linalg.norm(acceleration[:, [0, 2]], axis=1)
    margin = (config.hand_friction * traj.hand_normal_force_n.min(axis=1)
              - config.grip_margin * mass * in_face_plane / 2)
    return float(margin[mass > 0].min())


def max_contact_gap_m(robot: TrajOptRobot, traj: Trajectory, phases: list[Phase]) -> float:
    """Largest distance (m), along the contact normal, between a hand face and the surface it is pressed on, over
    the knots that prescribe it a force (the surface: the phase's path for the face, which the plans put on it)."""
    by_name = {p.name: p for p in phases}
    data = robot.model.createData()
    gap = 0.0
    for k, (name, t) in enumerate(_phase_times(list(zip(traj.phase, traj.t_s, strict=True)))):
        phase = by_name[name]
        pressed = [(i, side) for i, side in enumerate(HANDS)
                   if side in phase.contacts and traj.hand_force_ref_n[k, i] > 0.0]
        if not pressed:
            continue
        pin.framesForwardKinematics(robot.model, data, traj.q[k])
        for _, side in pressed:
            contact = phase.contacts[side]
            face = data.oMf[robot.hand_frame(side, contact.face)].translation
            gap = max(gap, abs(float(contact.axis @ (face - phase.hand_paths[side](t)))))
    return gap
