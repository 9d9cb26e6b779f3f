"""Unitree G1 (29 DoF) constants: joint names, motor-derived PD gains and the default standing pose.

Joint order is the MuJoCo model's (legs, waist, left arm, right arm); Pinocchio's is the same.
PD gains follow the usual reflected-inertia recipe (as in mjlab's G1 constants): for each motor type the reflected
rotor inertia I gives ``kp = I * w**2`` and ``kd = 2 * zeta * I * w`` at a natural frequency ``w`` and damping ratio
``zeta``. Torque limits are not repeated here: they are read from the model's ``actuatorfrcrange``.
"""

from __future__ import annotations

import math

LEG_JOINT_NAMES: tuple[str, ...] = tuple(
    f"{side}_{j}_joint"
    for side in ("left", "right")
    for j in ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")
)
WAIST_JOINT_NAMES: tuple[str, ...] = ("waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint")
ARM_JOINT_NAMES: tuple[str, ...] = tuple(
    f"{side}_{j}_joint"
    for side in ("left", "right")
    for j in ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_roll", "wrist_pitch", "wrist_yaw")
)
JOINT_NAMES: tuple[str, ...] = LEG_JOINT_NAMES + WAIST_JOINT_NAMES + ARM_JOINT_NAMES
"""The 29 actuated joints in model order."""

HANDS: tuple[str, ...] = ("left", "right")
FEET: tuple[str, ...] = ("left", "right")
END_EFFECTOR_SITES: tuple[str, ...] = ("left_palm", "right_palm", "left_foot", "right_foot")
"""Sites of the four end-effector targets (12 values): left hand, right hand, left foot, right foot."""
HAND_BODIES: dict[str, str] = {"left": "left_wrist_yaw_link", "right": "right_wrist_yaw_link"}
BASE_BODY = "pelvis"
TORSO_BODY = "torso_link"
ROOT_JOINT = "root_joint"

# Reflected rotor inertia (kg m^2) of the G1 motor types, from Unitree's motor data (as used by mjlab).
MOTOR_REFLECTED_INERTIA: dict[str, float] = {
    "5020": 0.003609725,
    "7520_14": 0.010177520,
    "7520_22": 0.025101925,
    "4010": 0.00425,
    "2x5020": 2 * 0.003609725,  # ankles and waist roll/pitch are driven by two 5020 motors through a linkage
}
JOINT_MOTOR: dict[str, str] = {
    **{f"{s}_hip_pitch_joint": "7520_14" for s in HANDS},
    **{f"{s}_hip_roll_joint": "7520_22" for s in HANDS},
    **{f"{s}_hip_yaw_joint": "7520_14" for s in HANDS},
    **{f"{s}_knee_joint": "7520_22" for s in HANDS},
    **{f"{s}_ankle_pitch_joint": "2x5020" for s in HANDS},
    **{f"{s}_ankle_roll_joint": "2x5020" for s in HANDS},
    "waist_yaw_joint": "7520_14",
    "waist_roll_joint": "2x5020",
    "waist_pitch_joint": "2x5020",
    **{f"{s}_{j}_joint": "5020" for s in HANDS for j in ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow")},
    **{f"{s}_wrist_roll_joint": "5020" for s in HANDS},
    **{f"{s}_{j}_joint": "4010" for s in HANDS for j in ("wrist_pitch", "wrist_yaw")},
}
PD_NATURAL_FREQUENCY_HZ: dict[str, float] = {"legs": 35.0, "waist": 25.0, "arms": 12.0}
"""Natural frequency per joint group. mjlab uses 10 Hz everywhere, with a balancing policy in the loop. Here the PD
loop alone must hold the stance: a PD-only stand is an inverted pendulum whose ankle-knee-hip series stiffness must
exceed m g h (about 220 N m/rad for G1); 10 Hz gives 57 N m/rad at the ankles, 35 Hz about 350 in series. The arms
are compliant because the controllers regulate contact force through the PD set-points (the paper's inner PD loop):
a set-point error becomes a force error through the joint stiffness, so a student's imitation error of ~0.03 rad is
~5 N at the palm with the shoulder at 57 N m/rad (20 Hz) and ~2 N at 21 N m/rad (12 Hz). The price is sag: gravity
lowers an unloaded hand by ~2 cm at 20 Hz and ~6 cm at 12 Hz (∝ 1/f²), which the set-points absorb (and for FCT
the TO's torque feedforward)."""
PD_DAMPING_RATIO = 2.0


def joint_group(joint: str) -> str:
    if joint in LEG_JOINT_NAMES:
        return "legs"
    if joint in WAIST_JOINT_NAMES:
        return "waist"
    return "arms"


def pd_gains(
    natural_frequency_hz: dict[str, float] | None = None, damping_ratio: float = PD_DAMPING_RATIO
) -> tuple[dict[str, float], dict[str, float]]:
    """Motor-derived ``(kp, kd)`` per joint name (N m/rad, N m s/rad)."""
    freq = PD_NATURAL_FREQUENCY_HZ if natural_frequency_hz is None else natural_frequency_hz
    kp: dict[str, float] = {}
    kd: dict[str, float] = {}
    for j in JOINT_NAMES:
        inertia = MOTOR_REFLECTED_INERTIA[JOINT_MOTOR[j]]
        w = 2.0 * math.pi * freq[joint_group(j)]
        kp[j] = inertia * w**2
        kd[j] = 2.0 * damping_ratio * inertia * w
    return kp, kd


# Default standing pose: knees slightly bent (a manipulation stance), forearms nearly horizontal (elbow 0 is a
# horizontal forearm, positive flexes it down), so the hands start above the tables (lowest hand point 0.726 m).
DEFAULT_JOINT_POS: dict[str, float] = {
    **{f"{s}_hip_pitch_joint": -0.20 for s in HANDS},
    **{f"{s}_knee_joint": 0.42 for s in HANDS},
    **{f"{s}_ankle_pitch_joint": -0.23 for s in HANDS},
    "left_shoulder_pitch_joint": 0.0,
    "right_shoulder_pitch_joint": 0.0,
    "left_shoulder_roll_joint": 0.20,
    "right_shoulder_roll_joint": -0.20,
    "left_elbow_joint": 0.30,
    "right_elbow_joint": 0.30,
}
DEFAULT_BASE_HEIGHT_M = 0.778
"""Pelvis height at which the default pose stands with the foot spheres touching the floor."""
