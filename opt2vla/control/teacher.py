"""The privileged teacher: a closed-loop controller around the TO reference that may use everything the simulator
knows (the reference at t, the true palm forces, the object's state, the arm Jacobians).

The open-loop TO command corrects nothing once the robot is off its reference, so a student that imitates it
inherits the open-loop failures (strokes that stick, pushes that stop short, grips that slip). The teacher adds, on
top of the TO set-points and the TO torque feedforward (``u / kp``, which a PD at the reference turns back into
``u``), two feedback loops that act through the arm joints' PD set-points:

* task-space tracking of each palm (position and orientation; an integral where no force loop acts),
  mapped to joint offsets by damped least squares on the 6x7 arm Jacobian;
* a force loop along each contact normal (PI on the measured palm force, with anti-windup), mapped by the arm's PD
  compliance: a hand force ``F`` needs joint torques ``J^T F``, i.e. set-point offsets ``J^T F / kp``. Where the
  force loop acts, the palm position is tracked in the contact's tangent plane only.

Every feedback term is bounded (the palm error per step, both integrals' contributions): DAgger asks the teacher to
label the student's states, and far off the reference an unbounded integral asked for hundreds of newtons, labels
no student could fit.

The phase logic a skill needs is in when the force loop acts (:func:`contact_phases`): wherever the reference holds
the hand in contact, except that a shelf push regulates force only once the box touches the wall. Before that the
hand tracks the push along the normal too, and once it touches the object it keeps advancing along the push
(a guarded move, ``push_lead_m`` beyond the palm) until the force loop may engage: a push whose commanded end
stops short of the wall (the command offsets of the training randomization, 2 cm) otherwise left the box short
(at 1-10 N, 54 % success where the offset was short, 87 % where it was long; ``results/README.md``).
The lead acts only once the reference's own push has ended (its palm moves slower than ``push_still_m_s`` along
the push): while the plan still pushes, the labels follow it. A lead during the whole push taught the student,
which does not see the wall contact, to keep pressing after it: the shelf student's closed-loop score with the
lead gated this way is 83.3 % where the ungated one's was 46.7 % (the gentle prompt 3.2 N issued, 3.2 N measured;
8.6 N ungated; ``results/README.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from opt2vla.friction import coulomb_drag
from opt2vla.robot import g1_constants as g1
from opt2vla.sim.batched import CONTROL_DT_S, N_ROBOT_QPOS
from opt2vla.skills import get_skill

ARM_JOINTS = {side: np.array([g1.JOINT_NAMES.index(j) for j in g1.ARM_JOINT_NAMES if j.startswith(side)])
              for side in g1.HANDS}


@dataclass(frozen=True)
class TeacherGains:
    """Feedback gains (per control step of 5 ms unless a unit says otherwise)."""

    position: float = 1.0  # fraction of the palm position error corrected through the set-points
    position_integral_per_s: float = 4.0  # where the force loop does not act (free space, a push)
    position_integral_limit_m: float = 0.03  # the most the integral term shifts a palm target
    max_position_error_m: float = 0.15  # larger palm errors are corrected at this length per step
    orientation: float = 0.5
    damping: float = 0.05  # damped least squares: lambda (m, rad)
    force: float = 0.6  # extra hand force per newton of force error
    force_integral_per_s: float = 15.0
    force_integral_limit_n: float = 25.0  # the most force the integral term adds (anti-windup)
    carry_time_constant_s: float = 0.2  # how fast an executed arm deviation no integral absorbs fades (follow)
    push_lead_m: float = 0.02  # a touching push keeps its target this far ahead until the force loop may engage
    push_still_m_s: float = 0.005  # ... once the reference palm moves slower than this along the push
    touch_force_n: float = 1.0  # a palm force above this in a contact phase: the hand touches the object


class PrivilegedTeacher:
    """Joint-position targets for ``num_envs`` simulations of one skill, with feedback state per simulation."""

    def __init__(self, skill: str, model: mujoco.MjModel, num_envs: int, kp: np.ndarray,
                 force_loop: bool = True, torque_feedforward: bool = True, gains: TeacherGains = TeacherGains()):
        self.skill, self.model, self.num_envs = skill, model, num_envs
        self.kp = np.asarray(kp, dtype=float)
        self.force_loop, self.torque_feedforward, self.gains = force_loop, torque_feedforward, gains
        self.faces = get_skill(skill).contact_faces
        self._data = mujoco.MjData(model)
        self._sites = [model.site(s).id for s in ("left_palm", "right_palm")]
        self._dofs = [6 + ARM_JOINTS[side] for side in g1.HANDS]
        self._force_integral = np.zeros((num_envs, 2))
        self._force_error = np.zeros((num_envs, 2))  # the last action's, for :meth:`follow`
        self._position_integral = np.zeros((num_envs, 2, 3))
        # what the last action's integral terms act through, for :meth:`follow`
        self._target = np.zeros((num_envs, len(g1.JOINT_NAMES)))
        self._regulated = np.zeros((num_envs, 2), dtype=bool)
        self._touched = np.zeros((num_envs, 2), dtype=bool)  # the palm touched the object in this contact phase
        self._previous_reference_palm = np.zeros((num_envs, 2, 3))  # the last action's, along the push
        self._has_previous_reference = np.zeros(num_envs, dtype=bool)
        self._force_direction = np.zeros((num_envs, 2, len(ARM_JOINTS["left"])))
        self._integral_map = np.zeros((num_envs, 2, len(ARM_JOINTS["left"]), 3))
        self._carry = np.zeros((num_envs, len(g1.JOINT_NAMES)))  # executed arm deviations, see :meth:`follow`
        self._reference_velocity = np.zeros((num_envs, 2, 3))  # the reference palms', over the last period
        self.friction_excess = np.zeros(num_envs)
        """Per simulation: the sliding friction of the surface minus the one the reference's drag was planned at
        (the env sets it per episode; 0 where no face slides with friction)."""

    def reset(self, ids: np.ndarray) -> None:
        self._force_integral[ids] = 0.0
        self._position_integral[ids] = 0.0
        self._carry[ids] = 0.0
        self._touched[ids] = False
        self._has_previous_reference[ids] = False

    def action(self, robot_qpos: np.ndarray, palm_force: np.ndarray, ref, object_qpos: np.ndarray) -> np.ndarray:
        """Joint-position targets (N, 29) for the next control period. ``robot_qpos`` (N, 36) measured,
        ``palm_force`` (N, 2) measured, ``ref`` the reference sample at the end of the period, ``object_qpos``
        (N, k) the scene's free bodies."""
        target = ref.joint_pos + (ref.joint_torque / self.kp if self.torque_feedforward else 0.0) + self._carry
        g, dt = self.gains, CONTROL_DT_S
        regulated, before_engagement = contact_phases(self.skill, ref.hand_in_contact, object_qpos)
        regulated &= self.force_loop
        self._touched = ref.hand_in_contact & (self._touched | (palm_force > g.touch_force_n))
        self._reference_velocity = np.where(self._has_previous_reference[:, None, None],
                                            ref.ee_pos[:, :2] - self._previous_reference_palm, 0.0) / dt
        leading = before_engagement & self._touched & ~self._reference_pushing(ref.ee_pos[:, :2])
        for e in range(self.num_envs):
            ref_rot = self._site_frames(np.concatenate([ref.base_pos[e], ref.base_quat[e], ref.joint_pos[e]]))[1]
            (pos, rot), jacobians = self._site_frames(robot_qpos[e]), self._jacobians()
            for h in (0, 1):
                error = _clip_norm(ref.ee_pos[e, h] - pos[h], g.max_position_error_m)
                face = self.faces.get(h)
                normal = None if face is None else np.asarray(face.normal)
                if regulated[e, h]:
                    error = error - (error @ normal) * normal
                elif leading[e, h]:
                    error = error - max(g.push_lead_m + error @ normal, 0.0) * normal  # >= the lead along -normal
                rot_error = 0.5 * np.cross(rot[h].T, ref_rot[h].T).sum(axis=0)
                if face is not None and ref.hand_in_contact[e, h]:
                    # lie flat on the surface (a full contact patch resists the object's pivoting); the rotation
                    # about the normal follows the reference
                    rot_error = (rot_error @ normal) * normal + np.cross(rot[h][:, 2], face.palm_axis)
                dx = np.concatenate([g.position * error + self._integral(e, h, error, regulated[e, h]),
                                     g.orientation * rot_error])
                jac = jacobians[h]
                dls = jac.T @ np.linalg.inv(jac @ jac.T + g.damping**2 * np.eye(6))
                dq = dls @ dx
                self._integral_map[e, h] = g.position_integral_per_s * dls[:, :3]
                if regulated[e, h]:
                    force_error = ref.contact_force_n[e, h] - palm_force[e, h]
                    self._force_error[e, h] = force_error
                    limit = g.force_integral_limit_n / g.force_integral_per_s
                    self._force_integral[e, h] = np.clip(self._force_integral[e, h] + force_error * dt, -limit, limit)
                    push = g.force * force_error + g.force_integral_per_s * self._force_integral[e, h]
                    # the hand pushes into the surface (along -normal): torques J^T F, set-point shift J^T F / kp
                    compliance = jac[:3].T / self.kp[ARM_JOINTS[g1.HANDS[h]]][:, None]
                    direction = compliance @ -normal
                    self._force_direction[e, h] = g.force_integral_per_s * direction
                    dq = dq + push * direction + compliance @ self._drag_correction(e, h, ref, normal)
                else:
                    self._force_integral[e, h] = 0.0
                target[e, ARM_JOINTS[g1.HANDS[h]]] += dq
        self._target[:], self._regulated[:] = target, regulated
        return target

    def follow(self, executed: np.ndarray, ids: np.ndarray) -> None:
        """Make simulations ``ids`` continue from the joint targets that were executed instead of the last
        :meth:`action` (back-calculation, as in tracking anti-windup). At each arm, the part of the difference an
        integral acts through is absorbed by it (the force integral along the contact normal, or the palm
        position integral), within its limit; the rest (the arm's posture about the palm task, which no feedback
        term of the teacher observes) is carried into the next targets and fades with
        ``carry_time_constant_s``.

        Under DAgger a student drives: without this the teacher's integrators sum errors along a trajectory its own
        actions did not make, and each label snaps the arm back to the TO's joint posture, which the student does
        not observe (its inputs hold end-effector targets, not TO joints): on its own states those labels could
        not be fit (arm action MSE 60x that on the teacher's states in a local pickup exploration; 3.5x with the
        carry). With it the label
        is the student's last action (which the student observes) plus the teacher's correction from the current
        state: a function of what the student sees. The legs are not carried: their TO posture is the stance.

        The force integral takes over the executed push in full, its proportional part included (a bumpless
        transfer that leaves the proportional term free): when it absorbed only the difference, the proportional
        term cancelled between consecutive labels, and a label corrected a student pressing 8.8 N too hard by
        0.7 N (15/s x 5 ms of the error), the size of the regression's own error; so the bench shelf student kept
        its bias (``results/explorations/contact_force_estimate.py``). Now the correction is the force loop's
        proportional gain plus one step's integral, 0.675 N per newton of force error."""
        g = self.gains
        force_limit = g.force_integral_limit_n / g.force_integral_per_s
        position_limit = g.position_integral_limit_m / g.position_integral_per_s
        fade = np.exp(-CONTROL_DT_S / g.carry_time_constant_s) if g.carry_time_constant_s > 0 else 0.0
        for e in ids:
            for h, side in enumerate(g1.HANDS):
                joints = ARM_JOINTS[side]
                delta = executed[e, joints] - self._target[e, joints]
                if self._regulated[e, h]:
                    v = self._force_direction[e, h]
                    # the integral takes over the proportional term's push too, so that the next label corrects
                    # the executed push by the whole force loop, not by one step's integral increment
                    handover = np.clip(self._force_integral[e, h]
                                       + g.force * self._force_error[e, h] / g.force_integral_per_s,
                                       -force_limit, force_limit)
                    self._force_integral[e, h] = np.clip(handover + delta @ v / (v @ v), -force_limit, force_limit)
                    absorbed = (self._force_integral[e, h] - handover) * v
                else:
                    shift = np.linalg.lstsq(self._integral_map[e, h], delta, rcond=None)[0]
                    before = self._position_integral[e, h].copy()
                    self._position_integral[e, h] = np.clip(before + shift, -position_limit, position_limit)
                    absorbed = self._integral_map[e, h] @ (self._position_integral[e, h] - before)
                self._carry[e, joints] = fade * (self._carry[e, joints] + delta - absorbed)

    def _drag_correction(self, e: int, h: int, ref, normal: np.ndarray) -> np.ndarray:
        """The force (world, N) the hand adds along its slide for the friction the plan did not carry: the
        reference's torques hold the planned drag; the surface's true friction differs by ``friction_excess``, so
        the hand pushes ``friction_excess * f_n`` along the reference palm's slip (``opt2vla/friction.py``)."""
        excess = self.friction_excess[e]
        if not excess:
            return np.zeros(3)
        return -coulomb_drag(excess, ref.contact_force_n[e, h], self._reference_velocity[e, h], normal)

    def _reference_pushing(self, reference_palm: np.ndarray) -> np.ndarray:
        """(N, 2): where the reference palm (N, 2, 3) moved faster than ``push_still_m_s`` along its contact
        face's push over the last control period (never in an episode's first action)."""
        moved = np.where(self._has_previous_reference[:, None, None], reference_palm - self._previous_reference_palm,
                         0.0)
        self._previous_reference_palm[:] = reference_palm
        self._has_previous_reference[:] = True
        pushing = np.zeros((self.num_envs, 2), dtype=bool)
        for h, face in self.faces.items():
            pushing[:, h] = moved[:, h] @ -np.asarray(face.normal) > self.gains.push_still_m_s * CONTROL_DT_S
        return pushing

    def _integral(self, e: int, h: int, error: np.ndarray, regulated: bool) -> np.ndarray:
        """Integral term of the palm position error where the force loop does not act: in free space (the hand
        must clear the shelf box before it lowers) and along a push that moves an object against friction. Reset
        where the force loop acts: in a grip, an integral of the palms' lag during the lift tilts the box out of a
        light grip."""
        if regulated:
            self._position_integral[e, h] = 0.0
        else:
            limit = self.gains.position_integral_limit_m / self.gains.position_integral_per_s
            self._position_integral[e, h] = np.clip(self._position_integral[e, h] + error * CONTROL_DT_S, -limit,
                                                    limit)
        return self.gains.position_integral_per_s * self._position_integral[e, h]

    def _site_frames(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Palm site positions (2, 3) and rotations (2, 3, 3) at a robot configuration (kinematics only)."""
        d = self._data
        d.qpos[:N_ROBOT_QPOS] = qpos
        mujoco.mj_kinematics(self.model, d)
        return d.site_xpos[self._sites].copy(), d.site_xmat[self._sites].reshape(2, 3, 3).copy()

    def _jacobians(self) -> list[np.ndarray]:
        """6x7 arm Jacobians (position rows, then rotation) of both palm sites at the last configuration."""
        mujoco.mj_comPos(self.model, self._data)
        out = []
        for site, dofs in zip(self._sites, self._dofs, strict=True):
            jacp, jacr = np.zeros((3, self.model.nv)), np.zeros((3, self.model.nv))
            mujoco.mj_jacSite(self.model, self._data, jacp, jacr, site)
            out.append(np.vstack([jacp[:, dofs], jacr[:, dofs]]))
        return out


def _clip_norm(vector: np.ndarray, limit: float) -> np.ndarray:
    norm = float(np.linalg.norm(vector))
    return vector if norm <= limit else vector * (limit / norm)


def contact_phases(skill: str, hand_in_contact: np.ndarray, object_qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two (N, 2) masks over the reference's contact phases of the skill's contact hands: where the force loop
    acts (where the skill engages it: a shelf push only once the box touches the right wall), and where it does not
    act yet (the push that brings the box there)."""
    sk = get_skill(skill)
    contact_hands = np.zeros(2, dtype=bool)
    contact_hands[list(sk.contact_faces)] = True
    in_contact = np.asarray(hand_in_contact, dtype=bool) & contact_hands
    engaged = sk.force_loop_engaged(object_qpos)[:, None]
    return in_contact & engaged, in_contact & ~engaged
