"""The phase plans of the three skills: where the hands go, when they touch, and what force they exert.

Forces are those the surface exerts on the hand (world frame). Positions come from the scene geometry of
``opt2vla.skills`` so that the reference library and the simulated scenes agree.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

from opt2vla.skills import box_pickup, shelf_push
from opt2vla.trajopt.problem import HandContact, Phase, PositionPath, RotationPath
from opt2vla.trajopt.robot import TrajOptRobot
from schemas.skills import BoxPickupParams, ShelfPushParams, WipeParams

GRAVITY_M_S2 = 9.81


def face_rotation(fingers: tuple[float, float, float], normal: tuple[float, float, float]) -> np.ndarray:
    """Orientation of a hand face (a site frame: x along the fingers, z the face's outward normal)."""
    x, z = np.asarray(fingers, dtype=float), np.asarray(normal, dtype=float)
    return np.column_stack([x, np.cross(z, x), z])


FORWARD = (1.0, 0.0, 0.0)
PALM_DOWN = face_rotation(FORWARD, (0.0, 0.0, -1.0))
PALM_FACING = {"left": face_rotation(FORWARD, (0.0, -1.0, 0.0)), "right": face_rotation(FORWARD, (0.0, 1.0, 0.0))}
"""Palms facing each other across a box."""
BACK_FACING_RIGHT = face_rotation(FORWARD, (0.0, -1.0, 0.0))

WIPE_STROKE_HALF_M = 0.06
WIPE_STROKE_PERIOD_S = 2.0
"""A 12 cm stroke at 2 s per back-and-forth. At 1.2 s (10 cm asked, 0.26 m/s peak) the TO's palm covered ~7 cm, so
the 5 cm success test failed a student covering less than 70 % of it (the bench wipe oracle passed the closed
loop's task gate in 12 of 30 episodes); at this speed the TO strokes ~10 cm and a DAgger student ~9.8 cm
(``results/README.md``, "Wipe: a stroke that reaches its amplitude")."""
WIPE_STROKES = 2
WIPE_CENTER_XY_M = np.array([0.40, -0.16])
PICKUP_LIFT_M = 0.10
SHELF_HOLD_S = 5.0
"""How long the box is pressed against the wall. The closed loop's band gate pools the issued force over the command
window, which also holds the push at the box's friction force (1.9 s at ~4 N): with a 2 s hold a 17.5 N reference
pooled to ~12 N, below the strong prompt's band on every scene; with 5 s, to 13.8 N (``prompt_band_ceiling.py``)."""
SHELF_BOX_FRICTION = shelf_push.BOX_FRICTION
SHELF_HAND_CLEARANCE_M = 0.09  # hand half-width (5.3 cm) plus margin above the box top
SHELF_APPROACH_CLEARANCE_M = 0.08  # beside the box face before contact: the hand half-thickness (3.3 cm) plus a
# margin for a lagging hand (at 5 cm, teacher episodes landed the hand on the box top and fell)


TOUCH_S = 0.4
"""Before a hand is prescribed a force, its contact holds it on the surface at zero force this long: the free
approach leaves the face up to ~1 cm off the surface, which the contact's Baumgarte stabilization closes."""


def touching(contact: HandContact) -> HandContact:
    """``contact``'s surface and face at zero force (the phase before its force ramps up)."""
    return HandContact(np.zeros(3), contact.axis, contact.face)


def min_jerk(start: np.ndarray, end: np.ndarray, duration_s: float) -> PositionPath:
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)

    def path(t: float) -> np.ndarray:
        s = min(max(t / duration_s, 0.0), 1.0)
        return start + (end - start) * (10 * s**3 - 15 * s**4 + 6 * s**5)

    return path


def hold(point: np.ndarray) -> PositionPath:
    point = np.asarray(point, dtype=float)
    return lambda t: point


def fixed(rotation: np.ndarray) -> RotationPath:
    return lambda t: rotation


def turn(start: np.ndarray, end: np.ndarray, duration_s: float) -> RotationPath:
    """Slerp from ``start`` to ``end`` with a min-jerk time law (no orientation jump at the start of a phase)."""
    q0, q1 = pin.Quaternion(start), pin.Quaternion(end)

    def path(t: float) -> np.ndarray:
        s = min(max(t / duration_s, 0.0), 1.0)
        return q0.slerp(10 * s**3 - 15 * s**4 + 6 * s**5, q1).matrix()

    return path


def _default_hands(robot: TrajOptRobot, faces: dict[str, str] | None = None) -> dict[str, pin.SE3]:
    """Where each hand's tracked face (default: palm) is at the default pose."""
    placements = robot.frame_placements(robot.x0[: robot.model.nq])
    faces = faces or {}
    return {s: placements[f"{s}_{faces.get(s, 'palm')}"] for s in ("left", "right")}


def wipe_plan(robot: TrajOptRobot, params: WipeParams, force_n: float, stroke_angle_deg: float = 0.0) -> list[Phase]:
    """Approach above the table, press the right palm down at ``force_n``, stroke back and forth along the
    (rotated) forward axis while pressing."""
    home = _default_hands(robot)
    top = params.table_height_m
    center = np.array([*WIPE_CENTER_XY_M, top])
    direction = np.array([np.cos(np.radians(stroke_angle_deg)), np.sin(np.radians(stroke_angle_deg)), 0.0])
    press = HandContact(np.array([0.0, 0.0, force_n]), axis=np.array([0.0, 0.0, 1.0]), ramp_s=0.4)

    def stroke(t: float) -> np.ndarray:
        return center + WIPE_STROKE_HALF_M * np.sin(2 * np.pi * t / WIPE_STROKE_PERIOD_S) * direction

    left = hold(home["left"].translation)
    rot = {"right": fixed(PALM_DOWN)}
    return [
        Phase("approach", 1.0, {"left": left, "right": min_jerk(home["right"].translation, center + [0, 0, 0.05], 1.0)},
              {"right": turn(home["right"].rotation, PALM_DOWN, 1.0)}),
        Phase("descend", 0.4, {"left": left, "right": min_jerk(center + [0, 0, 0.05], center, 0.4)}, rot),
        Phase("touch", TOUCH_S, {"left": left, "right": hold(center)}, rot, {"right": touching(press)}),
        Phase("press", 0.4, {"left": left, "right": hold(center)}, rot, {"right": press}),
        Phase("stroke", WIPE_STROKES * WIPE_STROKE_PERIOD_S, {"left": left, "right": stroke}, rot,
              {"right": HandContact(press.force_n, axis=press.axis)}),
    ]


def pickup_plan(robot: TrajOptRobot, params: BoxPickupParams, force_n: float) -> list[Phase]:
    """Both palms to the box sides, squeeze at ``force_n`` per hand, lift 10 cm carrying the box, hold."""
    home = _default_hands(robot)
    half = box_pickup.BOX_HALF_M
    box = np.array([*(box_pickup.BOX_NOMINAL_XY_M + [params.box_offset_x_m, params.box_offset_y_m]),
                    params.table_height_m + half[2]])
    side_sign = {"left": 1.0, "right": -1.0}
    grasp = {s: box + [0.0, side_sign[s] * half[1], 0.0] for s in side_sign}
    pre = {s: grasp[s] + [0.0, side_sign[s] * 0.05, 0.03] for s in side_sign}
    lifted = {s: grasp[s] + [0.0, 0.0, PICKUP_LIFT_M] for s in side_sign}
    squeeze = {s: HandContact(np.array([0.0, side_sign[s] * force_n, 0.0]), np.array([0.0, side_sign[s], 0.0]),
                              ramp_s=0.4) for s in side_sign}
    steady = {s: HandContact(c.force_n, c.axis) for s, c in squeeze.items()}

    def each(make: Callable[[str], PositionPath]) -> dict[str, PositionPath]:
        return {s: make(s) for s in side_sign}

    facing = {s: fixed(PALM_FACING[s]) for s in side_sign}
    mass = params.box_mass_kg
    return [
        Phase("approach", 1.2, each(lambda s: min_jerk(home[s].translation, pre[s], 1.2)),
              {s: turn(home[s].rotation, PALM_FACING[s], 1.2) for s in side_sign}),
        Phase("close", 0.4, each(lambda s: min_jerk(pre[s], grasp[s], 0.4)), facing),
        Phase("touch", TOUCH_S, each(lambda s: hold(grasp[s])), facing, {s: touching(c) for s, c in squeeze.items()}),
        Phase("squeeze", 0.6, each(lambda s: hold(grasp[s])), facing, squeeze),
        Phase("lift", 1.0, each(lambda s: min_jerk(grasp[s], lifted[s], 1.0)), facing, steady, carried_mass_kg=mass),
        Phase("hold", 2.0, each(lambda s: hold(lifted[s])), facing, steady, carried_mass_kg=mass),
    ]


def shelf_plan(robot: TrajOptRobot, params: ShelfPushParams, force_n: float) -> list[Phase]:
    """The back of the right hand against the box's left face, push the box to the right wall (against the box's
    friction on the board), then press it against the wall at ``force_n``."""
    faces = {"right": "back"}
    home = _default_hands(robot, faces)
    half = shelf_push.BOX_HALF_M
    box = np.array([*(shelf_push.BOX_NOMINAL_XY_M + [params.box_offset_x_m, params.box_offset_y_m]),
                    shelf_push.BOARD_TOP_Z_M + half[2]])
    touch = box + [0.0, half[1], 0.0]
    pre = touch + [0.0, SHELF_APPROACH_CLEARANCE_M, 0.04]
    at_wall = touch + [0.0, shelf_push.RIGHT_WALL.inner_y_m + half[1] - box[1], 0.0]
    push_force = np.array([0.0, SHELF_BOX_FRICTION * params.box_mass_kg * GRAVITY_M_S2, 0.0])
    axis = np.array([0.0, 1.0, 0.0])
    left = hold(home["left"].translation)
    rot = {"right": fixed(BACK_FACING_RIGHT)}
    push_s = 1.5
    # The hand starts right of the box and pushes from its left: it passes over the box, not through it.
    start = home["right"].translation
    clear_z = box[2] + half[2] + SHELF_HAND_CLEARANCE_M
    raised, across = np.array([*start[:2], clear_z]), np.array([*pre[:2], clear_z])
    turning = turn(home["right"].rotation, BACK_FACING_RIGHT, 1.4)  # over the raise and cross phases
    return [
        Phase("raise", 0.6, {"left": left, "right": min_jerk(start, raised, 0.6)}, {"right": turning},
              hand_faces=faces),
        Phase("cross", 0.8, {"left": left, "right": min_jerk(raised, across, 0.8)},
              {"right": lambda t: turning(t + 0.6)}, hand_faces=faces),
        Phase("lower", 0.5, {"left": left, "right": min_jerk(across, pre, 0.5)}, rot, hand_faces=faces),
        Phase("contact", 0.4, {"left": left, "right": min_jerk(pre, touch, 0.4)}, rot, hand_faces=faces),
        Phase("touch", TOUCH_S, {"left": left, "right": hold(touch)}, rot,
              {"right": touching(HandContact(push_force, axis, face="back"))}, faces),
        Phase("push", push_s, {"left": left, "right": min_jerk(touch, at_wall, push_s)}, rot,
              {"right": HandContact(push_force, axis, face="back", ramp_s=0.2)}, faces),
        Phase("hold", SHELF_HOLD_S, {"left": left, "right": hold(at_wall)}, rot,
              {"right": HandContact(np.array([0.0, force_n, 0.0]), axis, face="back", ramp_s=0.5,
                                    ramp_from_n=push_force)}, faces),
    ]
