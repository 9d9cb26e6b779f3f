"""The released dataset's contract: force bands and the words of their prompts (DESIGN §4; each skill has its
template), frame features, GR00T modality slices.

One frame per VLA command period (50 Hz). ``observation.state`` is the proprioceptive state a policy may read;
``action`` is the command the VLA is trained to issue: the four end-effector targets and the two palm force
references, exactly what the FCT controller consumes. End-effector positions (``action`` targets and
``observation.ee_pos``) are in the pelvis frame (the floating base: origin and orientation of the ``pelvis`` body),
which their element names say (``left_palm.x_in_pelvis``); the MCAP logs give the same targets in the world frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

DATASET_FPS = 50
CAMERA_KEY = "observation.images.chest"
CAMERA_SHAPE = (240, 320, 3)
ROBOT_TYPE = "unitree_g1"
ANNOTATION_KEY = "annotation.human.task_description"

FORCE_BANDS: dict[str, tuple[float, float]] = {"gentle": (0.0, 7.0), "firm": (7.0, 14.0), "strong": (14.0, 20.0)}
"""Nominal training ranges in N, shared by all skills (upper bound inclusive for the last band)."""
SCORING_BANDS: dict[str, tuple[float, float]] = {"gentle": (0.0, 9.0), "firm": (5.0, 16.0), "strong": (12.0, 22.0)}
MEAN_FORCE_TOLERANCE_N = 5.0
"""The scoring protocol's mean-force gate: an attempt's mean measured force within this of its mean issued force."""

BAND_WORDS: dict[str, dict[str, str]] = {band: {"adverb": adverb, "adjective": band} for band, adverb in
                                        (("gentle", "gently"), ("firm", "firmly"), ("strong", "strongly"))}
"""The words a prompt template fills in for each band (``Skill.prompt_template``)."""


def in_prompt_band(force_n: float, band: str) -> bool:
    """The scoring bands gentle [0, 9], firm (5, 16], strong (12, 22] N: the nominal ranges widened by 2 N and
    truncated at zero, so every band is open below except gentle, which is closed at 0."""
    if band not in SCORING_BANDS:
        raise ValueError(f"unknown prompt band {band!r} (allowed: {', '.join(SCORING_BANDS)})")
    low, high = SCORING_BANDS[band]
    above_low = force_n >= low if low == 0.0 else force_n > low
    return bool(above_low and force_n <= high)


def band_of(force_n: float) -> str:
    """The nominal band of a target force: gentle [0, 7), firm [7, 14), strong [14, 20]."""
    for band, (low, high) in FORCE_BANDS.items():
        if low <= force_n < high or (band == "strong" and force_n == high):
            return band
    raise ValueError(f"target force {force_n} N is outside the bands (0 to 20 N)")


EE_NAMES = ("left_palm", "right_palm", "left_foot", "right_foot")
EE_FRAME = "pelvis"
"""The frame of the dataset's end-effector positions."""
EE_POSITION_NAMES = [f"{e}.{a}_in_{EE_FRAME}" for e in EE_NAMES for a in "xyz"]
PALM_FORCE_VECTOR_NAMES = [f"{hand}_palm.force_{a}_world" for hand in ("left", "right") for a in "xyz"]
"""``observation.palm_force_vec``: the contact force on each hand (what it touches pushes it with), world frame."""
WRIST_WRENCH_NAMES = [f"{hand}_wrist.{q}" for hand in ("left", "right")
                      for q in ("fx", "fy", "fz", "tx", "ty", "tz")]
"""``observation.wrist_wrench``: each wrist's simulated 6-axis F/T sensor (N, N m), in the hand frame."""
ACTION_PARTS: dict[str, list[str]] = {
    "ee_target": EE_POSITION_NAMES,
    "force_ref": ["left_palm.force_ref", "right_palm.force_ref"],
}


def _slices(parts: dict[str, list[str]]) -> dict[str, dict[str, int]]:
    out, start = {}, 0
    for name, names in parts.items():
        out[name] = {"start": start, "end": start + len(names)}
        start += len(names)
    return out


@dataclass(frozen=True)
class FrameLayout:
    """Names and slices of the state and action vectors for a robot's joints (schemas know no robot model)."""

    joint_names: tuple[str, ...]
    arm_joint_names: tuple[str, ...]

    @property
    def state_parts(self) -> dict[str, list[str]]:
        return {
            "joint_pos": [f"{j}.pos" for j in self.joint_names],
            "joint_vel": [f"{j}.vel" for j in self.joint_names],
            "base_ang_vel": ["base.wx", "base.wy", "base.wz"],
            "projected_gravity": ["gravity.x", "gravity.y", "gravity.z"],
            "arm_torque": [f"{j}.torque" for j in self.arm_joint_names],
        }

    @property
    def state_names(self) -> list[str]:
        return [n for names in self.state_parts.values() for n in names]

    def features(self) -> dict:
        """LeRobot feature specs of a frame (LeRobot adds index, timestamp and task columns itself)."""

        def vector(names: list[str]) -> dict:
            return {"dtype": "float32", "shape": (len(names),), "names": list(names)}

        return {
            CAMERA_KEY: {"dtype": "video", "shape": CAMERA_SHAPE, "names": ["height", "width", "channels"]},
            "observation.state": vector(self.state_names),
            "action": vector([n for names in ACTION_PARTS.values() for n in names]),
            "observation.ee_pos": vector(EE_POSITION_NAMES),
            "observation.palm_force": vector(["left_palm.force", "right_palm.force"]),
            "observation.palm_force_vec": vector(PALM_FORCE_VECTOR_NAMES),
            "observation.wrist_wrench": vector(WRIST_WRENCH_NAMES),
            "observation.palm_contact": vector(["left_palm.contact", "right_palm.contact"]),
            "target_force_n": vector(["target_force_n"]),
        }

    def modality(self) -> dict:
        """GR00T's ``meta/modality.json``: state and action sub-key slices, the video key, the annotation."""
        return {
            "state": _slices(self.state_parts),
            "action": _slices(ACTION_PARTS),
            "video": {"chest": {"original_key": CAMERA_KEY}},
            "annotation": {"human.task_description": {"original_key": "task_index"}},
        }


CameraFormat = Literal["h264", "jpeg"]
"""How an episode's MCAP log carries the chest camera (``opt2vla.dataset.camera_stream``)."""


class RolloutConfig(BaseModel):
    """Rollout shards of one skill: how many episodes, how they are cut into shards, and the seed of the plan."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    episodes: int = Field(12, ge=1, description="episodes per skill, balanced over the force bands")
    episodes_per_shard: int = Field(4, ge=1, description="episodes per shard (one Prefect task and artifact each)")
    simulations_per_batch: int = Field(4, ge=1, description="episodes of a shard simulated at once")
    recorder: Literal["FCT", "teacher"] = Field("FCT", description=(
        "the controller that records the demonstrations: the deployable FCT student (the paper's), or the privileged "
        "feedback teacher it is distilled from (for presets whose student does not yet complete the tasks)"))
    max_attempts: int = Field(3, ge=1, description=(
        "attempts per planned episode (slot): a failed attempt is retried with a new seed and another trajectory of "
        "the same force band; only successful episodes are released, a slot out of attempts is reported"))
    seed: int = Field(0, description="seed of the episode plan (trajectories, appearances) and the reset noise")
    mcap_camera: CameraFormat = Field("h264", description=(
        "the MCAP logs' chest camera: H.264 (foxglove.CompressedVideo, a tenth of the bytes) or one JPEG per "
        "frame (foxglove.CompressedImage, for viewers without video)"))


class ReleaseConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field("g1-force-manipulation", pattern=r"^[a-z0-9][a-z0-9_.-]{0,63}$", description="dataset name")
