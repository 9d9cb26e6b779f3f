"""The paper's closed-loop scoring protocol (appendix "Force intervals and gates", "Repeated attempts and joint
success", "Aggregation") on one episode's trace of active VLA control (the 1.8 s initialization is not part of it).

Windows are half-open sample ranges ``(start, stop)``; a run of k samples lasts ``k * dt_s`` (each sample holds for
one control period). Only the issued commands define the windows; measured contact never does.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from opt2vla.sim.batched import CONTROL_DT_S
from opt2vla.skills.success import evaluated_hands, trace_success
from schemas.dataset import MEAN_FORCE_TOLERANCE_N, in_prompt_band

ACTIVE_FORCE_N = 0.5
"""A command is active while the maximum issued force over the evaluated hands exceeds this."""
WINDOW_START_S = 0.1
"""Active this long without a break opens a window."""
WINDOW_END_S = 0.2
"""Inactive this long without a break closes it; shorter interruptions stay inside."""

Window = tuple[int, int]
Gate = Literal["task", "band", "mean_force"]


@dataclass(frozen=True, eq=False)  # eq=False: fields are arrays
class EpisodeTrace:
    """One episode from the start of VLA control, T samples every ``dt_s``; forces in N, PALMS order (left, right).
    An early-terminated episode is the trace up to its termination, scored on what is there."""

    skill: str
    prompt_band: str  # gentle | firm | strong: the prompt's force level
    issued_force_n: np.ndarray  # (T, 2) the VLA's commanded palm forces
    measured_force_n: np.ndarray  # (T, 2)
    ee_pos: np.ndarray  # (T, 4, 3) world, EE_NAMES order
    object_pose: np.ndarray | None  # (T, 7) position + w, x, y, z of the skill's object; None for wipe
    scene: dict
    dt_s: float = CONTROL_DT_S
    terminated_early: bool = False


@dataclass(frozen=True)
class EpisodeScore:
    """The three gates and what they were computed from. Per-hand tuples follow ``hands``; they are None when the
    episode has no window."""

    skill: str
    prompt_band: str
    task: bool
    band: bool
    mean_force: bool
    first_unmet: Gate | None  # the failure breakdown's category; None when the episode succeeds
    windows: tuple[Window, ...]
    window_samples: int
    hands: tuple[int, ...]
    issued_mean_n: tuple[float, ...] | None
    measured_mean_n: tuple[float, ...] | None
    pointwise_mae_n: tuple[float, ...] | None  # mean |measured - issued| per hand over the windows
    terminated_early: bool

    @property
    def joint(self) -> bool:
        return self.task and self.band and self.mean_force

    @property
    def mean_force_error_n(self) -> float | None:
        """Table IV's episode mean-force error: |measured mean - issued mean| averaged over the evaluated hands."""
        if self.issued_mean_n is None:
            return None
        return float(np.mean(np.abs(np.subtract(self.measured_mean_n, self.issued_mean_n))))


def _samples(duration_s: float, dt_s: float) -> int:
    """The fewest samples that last ``duration_s`` (the tolerance keeps 0.1 / 0.005 at 20, not 21)."""
    return math.ceil(duration_s / dt_s - 1e-9)


def _runs(active: np.ndarray) -> list[tuple[bool, int, int]]:
    """(value, start, length) of every run of equal values."""
    if active.size == 0:
        return []
    starts = np.flatnonzero(np.concatenate(([True], active[1:] != active[:-1])))
    lengths = np.diff(np.append(starts, active.size))
    return [(bool(active[s]), int(s), int(n)) for s, n in zip(starts, lengths, strict=True)]


def command_windows(max_issued_force_n: np.ndarray, dt_s: float = CONTROL_DT_S) -> tuple[Window, ...]:
    """Command-active windows of the maximum issued force over the evaluated hands (T,): a window opens at the first
    sample of an active run lasting ``WINDOW_START_S`` and closes at the first sample of an inactive run lasting
    ``WINDOW_END_S`` (both backdated); a window still open at the end runs to the end."""
    active = np.asarray(max_issued_force_n) > ACTIVE_FORCE_N
    to_open, to_close = _samples(WINDOW_START_S, dt_s), _samples(WINDOW_END_S, dt_s)
    windows: list[Window] = []
    opened: int | None = None
    for value, start, length in _runs(active):
        if opened is None and value and length >= to_open:
            opened = start
        elif opened is not None and not value and length >= to_close:
            windows.append((opened, start))
            opened = None
    if opened is not None:
        windows.append((opened, active.size))
    return tuple(windows)


def window_mask(windows: Sequence[Window], n_samples: int) -> np.ndarray:
    """The union of ``windows`` as a boolean mask over the trace."""
    mask = np.zeros(n_samples, dtype=bool)
    for start, stop in windows:
        mask[start:stop] = True
    return mask


def attempt_intervals(windows: Sequence[Window], n_samples: int) -> tuple[Window, ...]:
    """Each window's task attempt: from its start to the next window's start, the last one to the end."""
    starts = [start for start, _ in windows]
    return tuple(zip(starts, [*starts[1:], n_samples][: len(starts)], strict=True))


def task_gate(trace: EpisodeTrace, windows: Sequence[Window]) -> bool:
    """Whether any task attempt passes the skill's success test on its own slice of the trace."""
    pose = trace.object_pose
    return any(
        trace_success(trace.skill, trace.scene, trace.ee_pos[start:stop], trace.measured_force_n[start:stop],
                      None if pose is None else pose[start:stop])
        for start, stop in attempt_intervals(windows, len(trace.issued_force_n)))


def _first_unmet(task: bool, band: bool, mean_force: bool) -> Gate | None:
    for gate, passed in (("task", task), ("band", band), ("mean_force", mean_force)):
        if not passed:
            return gate
    return None


def score_episode(trace: EpisodeTrace) -> EpisodeScore:
    """The task gate over the attempt intervals and both force gates on the union of the windows, each evaluated
    hand separately (all must pass); no window fails every gate."""
    hands = tuple(evaluated_hands(trace.skill))
    issued = np.asarray(trace.issued_force_n, dtype=float)
    measured = np.asarray(trace.measured_force_n, dtype=float)
    windows = command_windows(issued[:, hands].max(axis=1), trace.dt_s)
    mask = window_mask(windows, len(issued))
    task = task_gate(trace, windows)
    issued_mean = measured_mean = mae = None
    band = mean_force = False
    if mask.any():
        issued_mean = tuple(float(np.mean(issued[mask, h])) for h in hands)
        measured_mean = tuple(float(np.mean(measured[mask, h])) for h in hands)
        mae = tuple(float(np.mean(np.abs(measured[mask, h] - issued[mask, h]))) for h in hands)
        band = all(in_prompt_band(f, trace.prompt_band) for f in issued_mean)
        mean_force = all(abs(m - c) <= MEAN_FORCE_TOLERANCE_N for m, c in zip(measured_mean, issued_mean, strict=True))
    return EpisodeScore(
        skill=trace.skill, prompt_band=trace.prompt_band, task=task, band=band, mean_force=mean_force,
        first_unmet=_first_unmet(task, band, mean_force), windows=windows, window_samples=int(mask.sum()),
        hands=hands, issued_mean_n=issued_mean, measured_mean_n=measured_mean, pointwise_mae_n=mae,
        terminated_early=trace.terminated_early)


@dataclass(frozen=True)
class SuccessRates:
    """Table III's cumulative rates over every episode given, early-terminated and windowless ones included."""

    episodes: int
    terminated_early: int
    task: float
    task_band: float
    joint: float


def success_rates(scores: Sequence[EpisodeScore]) -> SuccessRates:
    if not scores:
        raise ValueError("success rates need at least one episode")
    return SuccessRates(
        episodes=len(scores), terminated_early=sum(s.terminated_early for s in scores),
        task=float(np.mean([s.task for s in scores])),
        task_band=float(np.mean([s.task and s.band for s in scores])),
        joint=float(np.mean([s.joint for s in scores])))


@dataclass(frozen=True)
class TrackingErrors:
    """Table IV's conditional errors (None when no episode contributes) and the contributing episodes."""

    mae_n: float | None
    mean_force_error_n: float | None
    episodes: int


def tracking_errors(scores: Sequence[EpisodeScore]) -> TrackingErrors:
    """One skill's Table IV errors over the episodes with a window (the others are excluded, not counted as zero).
    Pointwise MAE pools |measured - issued| over every window sample of every episode per hand, so longer windows
    weigh more, then averages the hands; the mean-force error averages the episodes' errors with equal weight."""
    if len({s.skill for s in scores}) > 1:
        raise ValueError(f"tracking errors are per skill, got {sorted({s.skill for s in scores})}")
    scored = [s for s in scores if s.window_samples]
    if not scored:
        return TrackingErrors(None, None, 0)
    samples = np.array([s.window_samples for s in scored], dtype=float)
    per_hand = np.array([s.pointwise_mae_n for s in scored]).T @ samples / samples.sum()
    return TrackingErrors(mae_n=float(per_hand.mean()),
                          mean_force_error_n=float(np.mean([s.mean_force_error_n for s in scored])),
                          episodes=len(scored))


def overall_tracking_errors(per_skill: Sequence[TrackingErrors]) -> TrackingErrors:
    """The overall row: an unweighted mean over the skills that have an error; episodes are summed."""
    mae = [e.mae_n for e in per_skill if e.mae_n is not None]
    mean = [e.mean_force_error_n for e in per_skill if e.mean_force_error_n is not None]
    return TrackingErrors(mae_n=float(np.mean(mae)) if mae else None,
                          mean_force_error_n=float(np.mean(mean)) if mean else None,
                          episodes=sum(e.episodes for e in per_skill))
