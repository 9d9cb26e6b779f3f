"""The paper's success criteria on synthetic traces, including the edge cases its appendix names."""

import numpy as np
import pytest

from opt2vla.skills.box_pickup import BOX_HALF_M, box_pickup_success
from opt2vla.skills.shelf_push import BOX_HALF_M as SHELF_BOX_HALF_M
from opt2vla.skills.shelf_push import RIGHT_WALL, shelf_push_success, wall_gap_m
from opt2vla.skills.wipe import wipe_strokes, wipe_success

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
TABLE_Z = 0.66


def _lifted(clearance_m: float, quat=IDENTITY) -> tuple[np.ndarray, np.ndarray]:
    pos = np.array([[0.36, 0.0, TABLE_Z + BOX_HALF_M[2]], [0.36, 0.0, TABLE_Z + BOX_HALF_M[2] + clearance_m]])
    return pos, np.array([IDENTITY, quat])


@pytest.mark.parametrize(("clearance", "expected"), [(0.0501, True), (0.0499, False), (0.10, True), (0.0, False)])
def test_pickup_needs_five_centimetres_of_clearance(clearance, expected):
    assert box_pickup_success(*_lifted(clearance), TABLE_Z) is expected


def test_pickup_uses_the_lowest_point_of_the_oriented_box():
    tilt = np.array([np.cos(np.pi / 8), np.sin(np.pi / 8), 0.0, 0.0])  # 45 degrees about x
    # the centre rises 6 cm, but a tilted box reaches further down than its half height
    assert not box_pickup_success(*_lifted(0.06, tilt), TABLE_Z)
    assert box_pickup_success(*_lifted(0.12, tilt), TABLE_Z)


def _box_at_gap(gap_m: float, x_m: float = 0.36, z_m: float = 0.74) -> np.ndarray:
    return np.array([[x_m, RIGHT_WALL.inner_y_m + SHELF_BOX_HALF_M[1] + gap_m, z_m]])


@pytest.mark.parametrize(
    ("gap_mm", "expected"),
    [(0.0, True), (-2.0, True), (-4.99, True), (-5.01, False), (0.009, True), (0.011, False), (3.0, False)],
)
def test_shelf_gap_band_is_minus_five_to_plus_hundredth_mm(gap_mm, expected):
    pos = _box_at_gap(gap_mm / 1000)
    assert wall_gap_m(pos, IDENTITY[None]) == pytest.approx(gap_mm / 1000)
    assert shelf_push_success(pos, IDENTITY[None]) is expected


def test_shelf_needs_overlap_with_the_wall_in_x_and_z():
    above = RIGHT_WALL.z_range_m[1] + SHELF_BOX_HALF_M[2] + 0.01
    in_front = RIGHT_WALL.x_range_m[0] - SHELF_BOX_HALF_M[0] - 0.01
    assert not shelf_push_success(_box_at_gap(0.0, z_m=above), IDENTITY[None])
    assert not shelf_push_success(_box_at_gap(0.0, x_m=in_front), IDENTITY[None])


def _trace(*segments: tuple[float, float, bool], step_m: float = 0.002) -> tuple[np.ndarray, np.ndarray]:
    """Piecewise-linear palm trace along the forward axis: (from_x, to_x, in_contact) segments."""
    xs, contact = [], []
    for start, stop, touching in segments:
        n = max(2, int(round(abs(stop - start) / step_m)) + 1)
        xs.append(np.linspace(start, stop, n))
        contact.append(np.full(n, touching))
    x = np.concatenate(xs)
    return np.stack([x, np.zeros_like(x)], 1), np.concatenate(contact)


def test_one_long_stroke_in_either_direction_succeeds():
    assert wipe_success(*_trace((0.40, 0.46, True)))
    assert wipe_success(*_trace((0.46, 0.40, True)))
    assert not wipe_success(*_trace((0.40, 0.44, True)))


def test_contact_loss_separates_strokes():
    xy, contact = _trace((0.40, 0.43, True), (0.43, 0.432, False), (0.432, 0.462, True))
    assert not wipe_success(xy, contact)
    assert [round(s.length_m, 3) for s in wipe_strokes(xy, contact, np.array([1.0, 0.0]))] == [0.03, 0.03]


def test_reversals_beyond_hysteresis_separate_strokes():
    # 4 cm forward, 4 cm back: two 4 cm strokes, neither long enough
    assert not wipe_success(*_trace((0.40, 0.44, True), (0.44, 0.40, True)))
    # a 1.5 cm retreat is a reversal: 3 + 1.5 + 3 cm strokes
    assert not wipe_success(*_trace((0.40, 0.43, True), (0.43, 0.415, True), (0.415, 0.445, True)))


def test_retreats_within_hysteresis_do_not_split_a_stroke():
    xy, contact = _trace((0.40, 0.43, True), (0.43, 0.425, True), (0.425, 0.46, True))
    strokes = wipe_strokes(xy, contact, np.array([1.0, 0.0]))
    assert len(strokes) == 1 and strokes[0].length_m == pytest.approx(0.06)
    assert wipe_success(xy, contact)


@pytest.mark.parametrize(("angle_deg", "expected"), [(25.0, True), (35.0, False), (180.0 + 20.0, True)])
def test_stroke_must_be_within_thirty_degrees_of_the_forward_axis(angle_deg, expected):
    direction = np.array([np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))])
    xy = np.array([0.40, 0.0]) + np.linspace(0.0, 0.07, 40)[:, None] * direction
    assert wipe_success(xy, np.ones(40, bool)) is expected


def test_forward_axis_follows_the_reset_heading():
    xy = np.array([0.40, 0.0]) + np.linspace(0.0, 0.07, 40)[:, None] * np.array([0.0, 1.0])
    assert not wipe_success(xy, np.ones(40, bool), forward_axis_xy=(1.0, 0.0))
    assert wipe_success(xy, np.ones(40, bool), forward_axis_xy=(0.0, 1.0))
