"""The paper's observation table (controller observation and state spaces) with G1's dimensions, as data.

Rows read like the table: name, dimension, actor, critic. The table notes become two flags: ``force`` rows (upper
body joint torque, reference upper-body torque, contact force, reference contact force) are absent from the MO
controller; the ``to_torque`` row (reference upper-body torque) is absent from FC as well. The actor group is what
rsl-rl calls "policy"; the critic reads it plus the "privileged" group.

One row is ours, not the paper's: ``ref_ee_motion``, how far each end-effector target moves over the next
``LEAD_TIMES_S`` (base frame). It stays deployable: the VLA's chunk holds the commands ahead (50 Hz commands, a
16-command chunk renewed every 10, so at least 6 commands, 120 ms, ahead). Without it the wipe student copied its
own action history and barely answered the moving target (its palm travelled 3 cm where the teacher's travelled
22 cm); with it, local wipe DAgger reached 79 % success after three rounds where it had reached 17 %
(``results/README.md``, "The wipe student").
"""

from __future__ import annotations

from dataclasses import dataclass

from opt2vla.robot import g1_constants as g1
from schemas.control import Variant, variant_includes

HISTORY = 10
LEAD_TIMES_S = (0.04, 0.08, 0.12)
"""The lead times of ``ref_ee_motion``: 2, 4 and 6 of the VLA's 50 Hz commands."""
N_JOINTS = len(g1.JOINT_NAMES)
N_ARM = len(g1.ARM_JOINT_NAMES)


@dataclass(frozen=True)
class ObsTerm:
    name: str
    dim: int
    actor: bool
    critic: bool
    force: bool = False
    to_torque: bool = False

    def used_by(self, variant: Variant) -> bool:
        return variant_includes(variant, self.force, self.to_torque)


OBSERVATION_TABLE: tuple[ObsTerm, ...] = (
    ObsTerm("base_lin_vel", 3, actor=True, critic=True),
    ObsTerm("base_ang_vel", 3, actor=True, critic=True),
    ObsTerm("projected_gravity", 3, actor=True, critic=True),
    ObsTerm("joint_pos_history", HISTORY * N_JOINTS, actor=True, critic=True),
    ObsTerm("joint_vel", N_JOINTS, actor=True, critic=True),
    ObsTerm("ref_ee_pos", 12, actor=True, critic=True),
    ObsTerm("ref_ee_motion", 12 * len(LEAD_TIMES_S), actor=True, critic=True),
    ObsTerm("action_history", HISTORY * N_JOINTS, actor=True, critic=True),
    ObsTerm("arm_torque", N_ARM, actor=True, critic=True, force=True),
    ObsTerm("ref_contact_force", 2, actor=True, critic=True, force=True),
    ObsTerm("base_pos", 3, actor=False, critic=True),
    ObsTerm("base_ori", 3, actor=False, critic=True),
    ObsTerm("ee_pos", 12, actor=False, critic=True),
    ObsTerm("ref_base_pos", 3, actor=False, critic=True),
    ObsTerm("ref_base_ori", 3, actor=False, critic=True),
    ObsTerm("ref_base_lin_vel", 3, actor=False, critic=True),
    ObsTerm("ref_base_ang_vel", 3, actor=False, critic=True),
    ObsTerm("ref_joint_pos", N_JOINTS, actor=False, critic=True),
    ObsTerm("ref_arm_torque", N_ARM, actor=False, critic=True, force=True, to_torque=True),
    ObsTerm("contact_force", 2, actor=False, critic=True, force=True),
    ObsTerm("pd_gains", 2 * N_JOINTS, actor=False, critic=True),
    ObsTerm("motor_strength", N_JOINTS, actor=False, critic=True),
)


def group_terms(variant: Variant) -> dict[str, tuple[ObsTerm, ...]]:
    """rsl-rl observation groups: ``policy`` (the actor's inputs) and ``privileged`` (the critic's extra inputs)."""
    used = [t for t in OBSERVATION_TABLE if t.used_by(variant)]
    return {"policy": tuple(t for t in used if t.actor), "privileged": tuple(t for t in used if not t.actor)}


def actor_columns(variant: Variant) -> dict[str, slice]:
    """Where each of the actor's observation terms sits in its ``policy`` vector."""
    columns, start = {}, 0
    for term in group_terms(variant)["policy"]:
        columns[term.name] = slice(start, start + term.dim)
        start += term.dim
    return columns


def group_dims(variant: Variant) -> dict[str, int]:
    return {group: sum(t.dim for t in terms) for group, terms in group_terms(variant).items()}


OBS_GROUPS = {"actor": ["policy"], "critic": ["policy", "privileged"]}
"""rsl-rl's ``obs_groups``: the asymmetric actor-critic (an empty mapping would silently give the critic the actor's
inputs)."""
