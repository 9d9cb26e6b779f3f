"""The closed-loop scoring protocol clause by clause, on synthetic traces at the 200 Hz controller rate."""

import numpy as np
import pytest

from opt2vla.evaluation.protocol import (
    EpisodeScore,
    EpisodeTrace,
    TrackingErrors,
    attempt_intervals,
    command_windows,
    overall_tracking_errors,
    score_episode,
    success_rates,
    tracking_errors,
)
from opt2vla.skills.box_pickup import BOX_HALF_M, LIFT_CLEARANCE_M
from opt2vla.skills.success import trace_success
from schemas.dataset import in_prompt_band

DT = 0.005
TABLE_M = 0.7


def steps(*segments: tuple[float, float], dt: float = DT) -> np.ndarray:
    """Piecewise-constant force: (seconds, newtons) segments."""
    return np.concatenate([np.full(round(seconds / dt), value, dtype=float) for seconds, value in segments])


def wipe_trace(right_n: np.ndarray, measured_n: np.ndarray | None = None, palm_x_m: np.ndarray | None = None,
               band: str = "firm", left_n: float = 0.0, terminated_early: bool = False) -> EpisodeTrace:
    """The right palm on the table (measured force = issued unless given), still unless ``palm_x_m`` moves it."""
    n = len(right_n)
    ee_pos = np.zeros((n, 4, 3))
    if palm_x_m is not None:
        ee_pos[:, 1, 0] = palm_x_m
    measured = right_n if measured_n is None else measured_n
    return EpisodeTrace(skill="wipe", prompt_band=band, issued_force_n=np.stack([np.full(n, left_n), right_n], 1),
                        measured_force_n=np.stack([np.zeros(n), measured], 1), ee_pos=ee_pos, object_pose=None,
                        scene={}, dt_s=DT, terminated_early=terminated_early)


def pickup_trace(issued_n: np.ndarray, measured_n: np.ndarray, lifted: bool = True, band: str = "firm"
                 ) -> EpisodeTrace:
    """Both hands' (T, 2) forces; the box stays lifted clear of the table (or on it) throughout."""
    n = len(issued_n)
    box = np.zeros((n, 7))
    box[:, 2] = TABLE_M + BOX_HALF_M[2] + (LIFT_CLEARANCE_M + 0.01 if lifted else 0.0)
    box[:, 3] = 1.0
    return EpisodeTrace(skill="box_pickup", prompt_band=band, issued_force_n=issued_n, measured_force_n=measured_n,
                        ee_pos=np.zeros((n, 4, 3)), object_pose=box, scene={"table_height_m": TABLE_M}, dt_s=DT)


# --- command-active windows


def test_a_start_needs_0_1_s_continuously_above_0_5_n():
    assert command_windows(steps((0.2, 0.0), (0.09, 8.0), (0.5, 0.0)), DT) == ()
    assert command_windows(steps((0.2, 0.0), (0.1, 8.0), (0.5, 0.0)), DT) == ((40, 60),)


def test_exactly_0_5_n_is_inactive():
    assert command_windows(steps((1.0, 0.5)), DT) == ()
    assert command_windows(steps((1.0, 0.51)), DT) == ((0, 200),)


def test_both_boundaries_are_backdated_to_the_qualifying_sequence():
    """The window starts where the 0.1 s run starts and ends where the 0.2 s quiet run starts."""
    force = steps((0.5, 0.0), (1.0, 10.0), (0.5, 0.3))
    assert command_windows(force, DT) == ((100, 300),)


@pytest.mark.parametrize(("gap_s", "expected"), [(0.19, ((0, 238),)), (0.21, ((0, 100), (142, 242)))])
def test_a_0_19_s_interruption_stays_inside_and_0_21_s_splits(gap_s, expected):
    force = steps((0.5, 10.0), (gap_s, 0.0), (0.5, 10.0), (0.5, 0.0))
    assert command_windows(force, DT) == expected


def test_short_bursts_inside_a_window_keep_it_open_and_outside_open_nothing():
    force = steps((0.5, 10.0), (0.15, 0.0), (0.02, 10.0), (0.15, 0.0), (0.5, 10.0), (0.3, 0.0), (0.05, 9.0),
                  (0.3, 0.0))
    assert command_windows(force, DT) == ((0, 264),)


def test_a_window_still_active_at_the_end_runs_to_the_end():
    assert command_windows(steps((0.5, 0.0), (1.0, 12.0)), DT) == ((100, 300),)
    # a quiet tail shorter than 0.2 s has not closed it either
    assert command_windows(steps((0.5, 0.0), (1.0, 12.0), (0.15, 0.0)), DT) == ((100, 330),)


def test_durations_follow_the_sample_period():
    dt = 0.01
    assert command_windows(steps((0.09, 8.0), (1.0, 0.0), dt=dt), dt) == ()
    assert command_windows(steps((0.1, 8.0), (1.0, 0.0), dt=dt), dt) == ((0, 10),)


def test_the_windows_follow_only_the_evaluated_hands():
    force = steps((1.0, 10.0))
    wipe = score_episode(wipe_trace(np.zeros_like(force), left_n=10.0))  # wipe scores the right hand only
    assert wipe.windows == ()
    pickup = score_episode(pickup_trace(np.stack([force, np.zeros_like(force)], 1), np.zeros((len(force), 2))))
    assert pickup.windows == ((0, 200),)  # the maximum over both pickup hands


def test_attempts_run_from_each_window_start_to_the_next_or_the_end():
    assert attempt_intervals(((10, 40), (100, 150), (300, 310)), 400) == ((10, 100), (100, 300), (300, 400))
    assert attempt_intervals((), 400) == ()


# --- pooled means and the force gates


def test_means_pool_the_union_of_windows_with_zero_measured_samples_and_without_the_gaps():
    """A 1 s window at 6 N and a 0.5 s one at 12 N: pooled 8 N, whatever the 0.3 s gap (3 N, ignored) holds;
    the measured force is 8 N in the first window and 0 N in the second: pooled 16/3 N."""
    issued = steps((1.0, 6.0), (0.3, 0.4), (0.5, 12.0))
    measured = steps((1.0, 8.0), (0.3, 3.0), (0.5, 0.0))
    score = score_episode(wipe_trace(issued, measured))
    assert score.windows == ((0, 200), (260, 360)) and score.window_samples == 300
    assert score.issued_mean_n == pytest.approx((8.0,))
    assert score.measured_mean_n == pytest.approx((16.0 / 3.0,))
    assert score.pointwise_mae_n == pytest.approx(((200 * 2.0 + 100 * 12.0) / 300,))
    assert score.band and score.mean_force


@pytest.mark.parametrize(("band", "force_n", "inside"), [
    ("gentle", 0.0, True), ("gentle", 9.0, True), ("gentle", 9.01, False), ("gentle", -0.01, False),
    ("firm", 5.0, False), ("firm", 5.01, True), ("firm", 16.0, True), ("firm", 16.01, False),
    ("strong", 12.0, False), ("strong", 12.01, True), ("strong", 22.0, True), ("strong", 22.01, False),
])
def test_band_edges(band, force_n, inside):
    assert in_prompt_band(force_n, band) is inside


@pytest.mark.parametrize(("band", "issued_n", "passes"), [
    ("gentle", 9.0, True), ("firm", 5.0, False), ("firm", 16.0, True), ("strong", 12.0, False),
    ("strong", 22.0, True),
])
def test_the_band_gate_on_the_pooled_issued_mean_at_the_edges(band, issued_n, passes):
    score = score_episode(wipe_trace(steps((1.0, issued_n)), band=band))
    assert score.issued_mean_n == (issued_n,) and score.band is passes


def test_an_unknown_band_is_refused():
    with pytest.raises(ValueError, match="unknown prompt band 'soft'"):
        in_prompt_band(3.0, "soft")


@pytest.mark.parametrize(("measured_n", "passes"), [(5.0, True), (4.99, False), (15.0, True), (15.01, False)])
def test_mean_force_agreement_allows_5_n_either_way(measured_n, passes):
    score = score_episode(wipe_trace(steps((1.0, 10.0)), steps((1.0, measured_n))))
    assert score.mean_force is passes


def test_one_pickup_hand_failing_fails_the_episode():
    """Both hands command 10 N; the left palm never touches (0 N measured): the right passes, the left fails."""
    n = 300
    issued = np.full((n, 2), 10.0)
    measured = np.stack([np.zeros(n), np.full(n, 9.0)], 1)
    score = score_episode(pickup_trace(issued, measured))
    assert score.hands == (0, 1) and score.measured_mean_n == pytest.approx((0.0, 9.0))
    assert score.task and score.band and not score.mean_force and not score.joint
    assert score.first_unmet == "mean_force"
    # the left hand commanding out of the firm band fails the band gate the same way
    issued[:, 0] = 20.0
    score = score_episode(pickup_trace(issued, np.full((n, 2), 10.0)))
    assert not score.band and score.first_unmet == "band"
    assert score_episode(pickup_trace(np.full((n, 2), 10.0), np.full((n, 2), 9.0))).joint


# --- the task gate and joint success


def _stroke(n_still: int, n_moving: int) -> np.ndarray:
    """Palm x: still, then a 10 cm stroke along the forward axis, then still at its end."""
    return np.concatenate([np.zeros(n_still), np.linspace(0.0, 0.1, n_moving)])


def test_a_task_completed_only_in_the_second_attempt_passes():
    """Window 1 (0-1 s) presses still; after a 0.3 s pause window 2 (1.3-2.3 s) wipes 10 cm."""
    issued = steps((1.0, 10.0), (0.3, 0.0), (1.0, 10.0))
    palm_x = _stroke(300, 160)
    trace = wipe_trace(issued, palm_x_m=palm_x)
    score = score_episode(trace)
    assert score.windows == ((0, 200), (260, 460))
    first, second = attempt_intervals(score.windows, len(issued))
    passes = [trace_success("wipe", {}, trace.ee_pos[a:b], trace.measured_force_n[a:b], None)
              for a, b in (first, second)]
    assert passes == [False, True]
    assert score.task and score.joint and score.first_unmet is None


def test_a_stroke_before_the_first_window_is_not_a_command_associated_attempt():
    """The palm wipes 10 cm in contact while the issued command stays at 0.4 N; the command then presses still."""
    issued = steps((1.0, 0.4), (1.0, 10.0))
    measured = steps((2.0, 10.0))
    palm_x = np.concatenate([np.linspace(0.0, 0.1, 150), np.full(250, 0.1)])
    score = score_episode(wipe_trace(issued, measured, palm_x))
    assert score.windows == ((200, 400),) and not score.task and score.first_unmet == "task"


def test_pickup_task_gate_reads_the_box():
    forces = np.full((300, 2), 10.0)
    assert score_episode(pickup_trace(forces, forces)).joint
    score = score_episode(pickup_trace(forces, forces, lifted=False))
    assert not score.task and score.band and score.mean_force and score.first_unmet == "task"


def test_no_window_fails_every_gate():
    force = steps((2.0, 0.3))
    score = score_episode(wipe_trace(force, steps((2.0, 10.0)), _stroke(200, 200)))
    assert score.windows == () and score.window_samples == 0
    assert not (score.task or score.band or score.mean_force or score.joint)
    assert score.first_unmet == "task"
    assert score.issued_mean_n is None and score.mean_force_error_n is None


# --- aggregation


def test_success_rates_keep_early_terminated_and_windowless_episodes_in_the_denominator():
    good = score_episode(wipe_trace(steps((1.0, 10.0)), palm_x_m=_stroke(0, 200)))
    task_only = score_episode(wipe_trace(steps((1.0, 10.0)), steps((1.0, 2.0)), _stroke(0, 200)))
    fell = score_episode(wipe_trace(steps((0.3, 10.0)), terminated_early=True))
    windowless = score_episode(wipe_trace(steps((1.0, 0.0))))
    rates = success_rates([good, task_only, fell, windowless])
    assert (rates.episodes, rates.terminated_early) == (4, 1)
    assert (rates.task, rates.task_band, rates.joint) == (0.5, 0.5, 0.25)
    with pytest.raises(ValueError):
        success_rates([])


def test_tracking_errors_pool_samples_average_hands_and_skip_windowless_episodes():
    """Pickup: a 1 s episode off by (1, 3) N and a 0.5 s one off by (4, 0) N: pooled per hand (2, 2) N, MAE 2 N;
    mean-force errors 2 and 2 N; the windowless episode contributes nothing."""
    def episode(seconds: float, issued_n: float, offset_n: tuple[float, float]) -> EpisodeScore:
        issued = np.full((round(seconds / DT), 2), issued_n)
        return score_episode(pickup_trace(issued, issued + np.array(offset_n)))

    scores = [episode(1.0, 10.0, (1.0, -3.0)), episode(0.5, 10.0, (4.0, 0.0)), episode(1.0, 0.0, (0.0, 0.0))]
    errors = tracking_errors(scores)
    assert errors.episodes == 2
    assert errors.mae_n == pytest.approx(np.mean([(200 * 1 + 100 * 4) / 300, (200 * 3 + 100 * 0) / 300]))
    assert errors.mean_force_error_n == pytest.approx(np.mean([np.mean([1, 3]), np.mean([4, 0])]))
    assert tracking_errors(scores[2:]) == TrackingErrors(None, None, 0)
    with pytest.raises(ValueError, match="per skill"):
        tracking_errors([scores[0], score_episode(wipe_trace(steps((1.0, 10.0))))])


def test_the_overall_errors_weigh_skills_equally():
    overall = overall_tracking_errors([TrackingErrors(1.0, 2.0, 30), TrackingErrors(3.0, 1.0, 10),
                                       TrackingErrors(None, None, 0)])
    assert overall == TrackingErrors(2.0, 1.5, 40)
