"""The paper's hardware force metrics ("RL force tracking") on episode MCAP logs: per skill, the force MAE with a
seeded 95 % bootstrap CI, and the R² and calibration slope of measured vs reference force.

Every metric reads the ``/palm_force`` topic (measured and reference palm normal force) over the sustained-contact
phase of ``opt2vla.control.rollout.sustained_window``: the reference holds the evaluated hands at the episode's
target force (metadata ``target_force_n``); for pickup, only the final 2 s of holding, counted back from the
log's last sample. The MAE pools |measured - reference| over every phase sample of the evaluated hands. The CI
resamples whole episodes (the paper's trials: samples of one episode are not independent), and the fit, like the
paper's per-trial markers and least-squares lines, regresses each episode's mean measured force on its mean
reference force.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader

from opt2vla.control.references import ReferenceSample
from opt2vla.control.rollout import sustained_window
from opt2vla.dataset.mcap_log import LOG_EPOCH_NS, PALMS
from opt2vla.dataset.mcap_metadata import read_episode_metadata
from opt2vla.robot import g1_constants as g1
from opt2vla.skills import skill_names
from opt2vla.skills.success import evaluated_hands

PALM_FORCE_TOPIC = "/palm_force"
CONFIDENCE = 0.95
BOOTSTRAP_RESAMPLES = 2000


class ScoreInputError(ValueError):
    """A log that cannot be scored; the message names the file and what it lacks."""


@dataclass(frozen=True, eq=False)  # eq=False: fields are arrays
class PalmForceLog:
    """One episode's ``/palm_force`` topic, T samples; forces in N, PALMS order."""

    path: Path
    skill: str
    target_force_n: float
    t_s: np.ndarray  # (T,) from the episode start
    measured_n: np.ndarray  # (T, 2)
    reference_n: np.ndarray  # (T, 2)


def palm_force_series(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """An episode MCAP's ``/palm_force`` as (t_s (T,), measured (T, 2), reference (T, 2)) and its episode metadata;
    ScoreInputError for a file that lacks either."""
    path = Path(path)
    try:
        with open(path, "rb") as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            if summary is None or PALM_FORCE_TOPIC not in {c.topic for c in summary.channels.values()}:
                raise ScoreInputError(f"{path}: no {PALM_FORCE_TOPIC} topic (the measured and reference palm forces)")
            messages = [(m.log_time, json.loads(m.data))
                        for _, _, m in reader.iter_messages(topics=[PALM_FORCE_TOPIC])]
        metadata = read_episode_metadata(path)
    except McapError as exc:
        raise ScoreInputError(f"{path}: not a readable MCAP file ({exc})") from None
    except KeyError:
        raise ScoreInputError(f"{path}: no episode metadata records (an opt2vla episode log has them)") from None
    forces = np.array([[[m[p]["measured"], m[p]["reference"]] for p in PALMS] for _, m in messages],
                      dtype=float).reshape(-1, len(PALMS), 2)
    t_s = (np.array([t for t, _ in messages], dtype=np.int64) - LOG_EPOCH_NS) / 1e9
    return t_s, forces[..., 0], forces[..., 1], metadata


def palm_error_series(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """An episode MCAP's palm tracking error from ``/tf`` (measured minus target palm frame) in the base-relative
    reset-heading frame (x forward, y left, z up of the pelvis's heading at the first sample): (t_s (T,),
    error (T, 2, 3) m, PALMS order)."""
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

    times, errors, yaw = [], [], None
    with open(path, "rb") as stream:
        for _, _, message in make_reader(stream).iter_messages(topics=["/tf"]):
            frames = {f.child_frame_id: f for f in FrameTransforms.FromString(message.data).transforms}
            if yaw is None:
                q = frames[g1.BASE_BODY].rotation
                yaw = np.arctan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y ** 2 + q.z ** 2))
            xyz = {name: np.array([f.translation.x, f.translation.y, f.translation.z]) for name, f in frames.items()}
            errors.append([xyz[f"measured_{p}"] - xyz[f"target_{p}"] for p in PALMS])
            times.append(message.log_time)
    c, s_ = np.cos(yaw), np.sin(yaw)
    heading = np.array([[c, s_, 0.0], [-s_, c, 0.0], [0.0, 0.0, 1.0]])  # world -> reset heading
    return (np.array(times, dtype=np.int64) - LOG_EPOCH_NS) / 1e9, np.asarray(errors) @ heading.T


def read_palm_force(path: Path) -> PalmForceLog:
    """The palm-force topic and the skill and target force of an episode MCAP; ScoreInputError for anything else."""
    path = Path(path)
    t_s, measured, reference, metadata = palm_force_series(path)
    for key in ("skill", "target_force_n"):
        if key not in metadata:
            raise ScoreInputError(f"{path}: the episode metadata has no {key!r}")
    if metadata["skill"] not in skill_names():
        raise ScoreInputError(f"{path}: unknown skill {metadata['skill']!r} (allowed: {', '.join(skill_names())})")
    return PalmForceLog(path=path, skill=metadata["skill"], target_force_n=float(metadata["target_force_n"]),
                        t_s=t_s, measured_n=measured, reference_n=reference)


def _contact_reference(reference_n: np.ndarray) -> ReferenceSample:
    """The log's samples as a ReferenceSample (time on its batch axis) for ``sustained_window``, which reads only
    the contact force and contact flags; a reference force exists only in contact. The kinematics are zero views."""
    n, joints = len(reference_n), len(g1.JOINT_NAMES)

    def zeros(*shape: int) -> np.ndarray:
        return np.broadcast_to(0.0, (n, *shape))

    return ReferenceSample(base_pos=zeros(3), base_quat=zeros(4), base_lin_vel_world=zeros(3),
                           base_ang_vel_local=zeros(3), joint_pos=zeros(joints), joint_vel=zeros(joints),
                           joint_torque=zeros(joints), ee_pos=zeros(4, 3), contact_force_n=reference_n,
                           hand_in_contact=reference_n > 0.0)


def sustained_mask(log: PalmForceLog) -> np.ndarray:
    """Which samples (T,) are in the sustained-contact phase; the log ends where its trajectory ends."""
    n = len(log.t_s)
    if n == 0:
        return np.zeros(0, dtype=bool)
    return sustained_window(log.skill, _contact_reference(log.reference_n), np.full(n, log.target_force_n),
                            np.full(n, log.t_s[-1]), log.t_s)


def _fit(reference_n: np.ndarray, measured_n: np.ndarray) -> tuple[float | None, float | None, float | None]:
    """(slope, intercept, R²) of the least-squares line measured = slope * reference + intercept; None where the
    references (slope) or the measured forces (R²) do not vary."""
    if len(reference_n) < 2 or np.ptp(reference_n) == 0.0:
        return None, None, None
    slope, intercept = np.polyfit(reference_n, measured_n, 1)
    total = float(np.sum(np.square(measured_n - measured_n.mean())))
    residual = float(np.sum(np.square(measured_n - (slope * reference_n + intercept))))
    return float(slope), float(intercept), (1.0 - residual / total) if total > 0.0 else None


def force_metrics(logs: Sequence[PalmForceLog], seed: int = 0, resamples: int = BOOTSTRAP_RESAMPLES) -> dict:
    """One skill's metrics over its logs; the CI needs two episodes with phase samples, the fit two distinct
    reference means."""
    skills = {log.skill for log in logs}
    if len(skills) != 1:
        raise ValueError(f"force metrics are per skill, got {sorted(skills)}")
    hands = evaluated_hands(logs[0].skill)
    abs_sum, count, reference_mean, measured_mean = [], [], [], []
    for log in logs:
        mask = sustained_mask(log)
        if not mask.any():
            continue
        measured, reference = log.measured_n[mask][:, hands], log.reference_n[mask][:, hands]
        abs_sum.append(float(np.abs(measured - reference).sum()))
        count.append(measured.size)
        reference_mean.append(float(reference.mean()))
        measured_mean.append(float(measured.mean()))
    result = {"episodes": len(logs), "scored_episodes": len(count), "samples": int(sum(count)), "mae_n": None,
              "mae_ci95_n": None, "r2": None, "calibration_slope": None, "calibration_intercept_n": None}
    if not count:
        return result
    abs_sum_a, count_a = np.array(abs_sum), np.array(count, dtype=float)
    result["mae_n"] = float(abs_sum_a.sum() / count_a.sum())
    if len(count) >= 2:
        pick = np.random.default_rng(seed).integers(0, len(count), size=(resamples, len(count)))
        boot = abs_sum_a[pick].sum(axis=1) / count_a[pick].sum(axis=1)
        tail = 100.0 * (1.0 - CONFIDENCE) / 2.0
        result["mae_ci95_n"] = [float(v) for v in np.percentile(boot, [tail, 100.0 - tail])]
    slope, intercept, r2 = _fit(np.array(reference_mean), np.array(measured_mean))
    result.update(r2=r2, calibration_slope=slope, calibration_intercept_n=intercept)
    return result


def score_files(paths: Sequence[Path], seed: int = 0, resamples: int = BOOTSTRAP_RESAMPLES) -> dict:
    """``{"seed", "resamples", "skills": {skill: metrics}}`` over every file, grouped by the skill each names."""
    by_skill: dict[str, list[PalmForceLog]] = {}
    for path in paths:
        log = read_palm_force(path)
        by_skill.setdefault(log.skill, []).append(log)
    return {"seed": seed, "resamples": resamples,
            "skills": {skill: force_metrics(logs, seed, resamples) for skill, logs in sorted(by_skill.items())}}
