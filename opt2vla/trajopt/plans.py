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
from schemas.to_generation import PICKUP_DURATION_S, SHELF_DURATION_S, WIPE_DURATION_S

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
WIPE_SEGMENT_S = 1.0
"""One way of a stroke, 12 cm end to end in 1 s (min-jerk, 0.225 m/s peak), at rest at each reversal. At 10 cm in
0.6 s the palm of an earlier plan covered ~7 cm and students failed the 5 cm success test (``results/README.md``,
"Wipe: a stroke that reaches its amplitude")."""
WIPE_BEFORE_STROKES_S = 2.2  # approach, descend, touch, press
PICKUP_BEFORE_HOLD_S = 3.6  # approach, close, touch, squeeze, lift
SHELF_BEFORE_HOLD_S = 4.2  # raise, cross, lower, contact, touch, push
"""The phases before each skill's last one (s); the last runs to the episode's duration (``schemas.to_generation``:
the paper's 15 s wipe of back-and-forth strokes, 20 s pickup lifted and held, 15 s shelf push pressed and held)."""
WIPE_CENTER_XY_M = np.array([0.40, -0.16])
PICKUP_LIFT_M = 0.10
SHELF_BOX_FRICTION = shelf_push.BOX_FRICTION
SHELF_HAND_CLEARANCE_M = 0.09  # hand half-width (5.3 cm) plus margin above the box top
SHELF_APPROACH_CLEARANCE_M = 0.08  # beside the box face before contact: the hand half-thickness (3.3 cm) plus a
# margin for a lagging hand (at 5 cm, teacher episodes landed the hand on the box top and fell)


TOUCH_S = 0.4
"""Before a hand is prescribed a force, its contact holds it on the surface at zero force this long: the free
approach leaves the face up to ~1 cm off the surface, which the contact's Baumgarte stabilization closes."""


def touching(contact: HandContact) -> HandContact:
    """``contact``'s surface and face at zero force (the phase before its force ramps up)."""
    return HandContact(np.zeros(3), contact.axis, contact.face, sliding_friction=contact.sliding_friction)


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


def back_and_forth(center: np.ndarray, direction: np.ndarray, half_m: float, segment_s: float,
                   double_strokes: int) -> tuple[PositionPath, float]:
    """A path from ``center`` out to ``+half_m`` along ``direction``, ``double_strokes`` times to ``-half_m`` and back,
    and back to ``center``, each leg a min-jerk segment (at rest at every reversal); and its duration."""
    center, direction = np.asarray(center, dtype=float), np.asarray(direction, dtype=float)
    stops = [0.0, *([half_m, -half_m] * double_strokes), half_m, 0.0]
    legs = [(a, b, segment_s / 2 if 0.0 in (a, b) else segment_s) for a, b in zip(stops, stops[1:], strict=False)]
    starts = np.cumsum([0.0, *(d for _, _, d in legs)])

    def path(t: float) -> np.ndarray:
        i = int(np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(legs) - 1))
        a, b, duration = legs[i]
        return center + min_jerk(a * direction, b * direction, duration)(t - starts[i])

    return path, float(starts[-1])


def wipe_plan(robot: TrajOptRobot, params: WipeParams, force_n: float, stroke_angle_deg: float = 0.0,
              duration_s: float = WIPE_DURATION_S) -> list[Phase]:
    """Approach above the table, press the right palm down at ``force_n``, stroke back and forth along the
    (rotated) forward axis while pressing, against the table's drag (``params.table_friction``): as many double
    strokes as fill ``duration_s`` (at least one)."""
    home = _default_hands(robot)
    top = params.table_height_m
    center = np.array([*WIPE_CENTER_XY_M, top])
    direction = np.array([np.cos(np.radians(stroke_angle_deg)), np.sin(np.radians(stroke_angle_deg)), 0.0])
    press = HandContact(np.array([0.0, 0.0, force_n]), axis=np.array([0.0, 0.0, 1.0]), ramp_s=0.4,
                        sliding_friction=params.table_friction)

    double_strokes = max(1, round((duration_s - WIPE_BEFORE_STROKES_S - WIPE_SEGMENT_S) / (2 * WIPE_SEGMENT_S)))
    stroke, stroke_s = back_and_forth(center, direction, WIPE_STROKE_HALF_M, WIPE_SEGMENT_S, double_strokes)
    left = hold(home["left"].translation)
    rot = {"right": fixed(PALM_DOWN)}
    return [
        Phase("approach", 1.0, {"left": left, "right": min_jerk(home["right"].translation, center + [0, 0, 0.05], 1.0)},
              {"right": turn(home["right"].rotation, PALM_DOWN, 1.0)}),
        Phase("descend", 0.4, {"left": left, "right": min_jerk(center + [0, 0, 0.05], center, 0.4)}, rot),
        Phase("touch", TOUCH_S, {"left": left, "right": hold(center)}, rot, {"right": touching(press)}),
        Phase("press", 0.4, {"left": left, "right": hold(center)}, rot, {"right": press}),
        Phase("stroke", stroke_s, {"left": left, "right": stroke}, rot,
              {"right": HandContact(press.force_n, axis=press.axis, sliding_friction=params.table_friction)}),
    ]


def pickup_plan(robot: TrajOptRobot, params: BoxPickupParams, force_n: float,
                duration_s: float = PICKUP_DURATION_S) -> list[Phase]:
    """Both palms to the box sides, squeeze at ``force_n`` per hand, lift 10 cm carrying the box, hold to
    ``duration_s``."""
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
        Phase("hold", duration_s - PICKUP_BEFORE_HOLD_S, each(lambda s: hold(lifted[s])), facing, steady,
              carried_mass_kg=mass),
    ]


def shelf_plan(robot: TrajOptRobot, params: ShelfPushParams, force_n: float,
               duration_s: float = SHELF_DURATION_S) -> list[Phase]:
    """The back of the right hand against the box's left face, push the box to the right wall (against the box's
    friction on the board), then press it against the wall at ``force_n`` to ``duration_s``. The closed loop's
    band gate pools the issued force over the command window, which also holds the push at the box's friction
    force (1.9 s at ~4 N): with a 2 s hold a 17.5 N reference pooled to ~12 N, below the strong prompt's band;
    with 5 s, to 13.8 N (``results/explorations/prompt_band_ceiling.py``); the paper's 15 s episode holds 10.8 s."""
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
        Phase("hold", duration_s - SHELF_BEFORE_HOLD_S, {"left": left, "right": hold(at_wall)}, rot,
              {"right": HandContact(np.array([0.0, force_n, 0.0]), axis, face="back", ramp_s=0.5,
                                    ramp_from_n=push_force)}, faces),
    ]
