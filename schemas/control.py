"""Controller configuration: the paper's variants (motion-only, force-conditioned, force-conditioned with TO torque
supervision) and its domain randomization."""

from __future__ import annotations

from enum import StrEnum
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from schemas.skills import WIPE_TABLE_FRICTION_RANGE


class Variant(StrEnum):
    MO = "MO"
    FC = "FC"
    FCT = "FCT"


class Randomization(BaseModel):
    """The paper's domain-randomization table (standard deviations of additive Gaussian noise; uniform ranges)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    ref_ee_pos_std_m: float = Field(0.02, ge=0, description=(
        "the end-effector commands' noise, drawn once per episode and followed by the teacher (see the env)"))
    ref_contact_force_std_n: float = Field(2.0, ge=0, description=(
        "the force commands' noise, drawn once per episode and followed by the teacher"))
    joint_pos_std_rad: float = Field(0.0875, ge=0)
    joint_vel_std_rad_s: float = Field(0.075, ge=0)
    base_lin_vel_std_m_s: float = Field(0.075, ge=0)
    base_ang_vel_std_rad_s: float = Field(0.075, ge=0)
    gravity_proj_std: float = Field(0.0375, ge=0)
    action_delay_s: tuple[float, float] = (0.0, 0.02)
    motor_strength: tuple[float, float] = (0.95, 1.05)
    pd_gain_factor: tuple[float, float] = (0.9, 1.1)
    reset_joint_pos_std_rad: float = Field(0.03, ge=0)
    reset_noise_joints: Literal["all", "arms_and_legs", "arms"] = Field("all", description=(
        "the joints whose reset position is perturbed: all (training, rollouts, Table I), or the closed-loop "
        "protocol's arms and legs (pickup, wiping) and arms only, legs at the prescribed posture (shelf)"))
    reset_joint_vel_std_rad_s: float = Field(0.06, ge=0)
    reset_root_vel_std_m_s: float = Field(0.05, ge=0)
    gravity_factor: tuple[float, float] = (0.9, 1.1)
    table_height_offset_m: tuple[float, float] = (-0.01, 0.01)
    table_friction: tuple[float, float] = Field(WIPE_TABLE_FRICTION_RANGE, description=(
        "the wiping hand's sliding friction on the tabletop (Coulomb mu), drawn per episode in training, evaluation "
        "and recording (cloth or a sponge on laminate or wood: 0.3-0.6); a [low, high] pair, equal for a fixed mu"))

    @model_validator(mode="after")
    def _ordered_ranges(self) -> Randomization:
        for name in ("action_delay_s", "motor_strength", "pd_gain_factor", "gravity_factor", "table_height_offset_m",
                     "table_friction"):
            low, high = getattr(self, name)
            if low > high:
                raise ValueError(f"randomization.{name} must be a [low, high] pair with low <= high, got {[low, high]}")
        if self.table_friction[0] <= 0:
            raise ValueError(f"randomization.table_friction must be positive, got {list(self.table_friction)}")
        return self


def variant_includes(variant: Variant, force: bool, to_torque: bool) -> bool:
    """The paper's table notes: force-related rows are absent from MO, the TO reference torque from FC too."""
    if variant == Variant.MO:
        return not force
    if variant == Variant.FC:
        return not to_torque
    return True


class ControlEnvConfig(BaseModel):
    """The force-tracking training environment."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    action_scale: float = Field(0.25, gt=0, description="rad of joint set-point offset per unit of action")
    min_base_height_m: float = Field(0.55, gt=0, description="below this the robot has fallen")
    max_tilt_cos: float = Field(0.7, gt=0, le=1, description="fallen when the base z axis is this far from up")
    max_ee_error_m: float = Field(0.25, gt=0, description="terminate when a hand is this far from its reference")
    randomization: Randomization = Randomization()


class PPOSettings(BaseModel):
    """rsl-rl PPO settings (the anchors are the G1 settings of mjlab / MuJoCo Playground: 24 steps per env,
    5 epochs x 4 mini-batches, lr 1e-3 adaptive, gamma 0.99, lambda 0.95, clip 0.2, entropy 0.005, observation
    normalization), plus an optional imitation warm start of the actor on the TO commands, which the CPU presets
    use because they cannot afford the paper's sample budget."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    num_envs: int = Field(256, ge=1)
    iterations: int = Field(1000, ge=0)
    num_steps_per_env: int = Field(24, ge=1)
    hidden_dims: tuple[int, ...] = (512, 256, 128)
    init_noise_std: float = Field(1.0, gt=0)
    learning_rate: float = Field(1e-3, gt=0)
    num_learning_epochs: int = Field(5, ge=1)
    num_mini_batches: int = Field(4, ge=1)
    gamma: float = Field(0.99, gt=0, le=1)
    lam: float = Field(0.95, gt=0, le=1)
    clip_param: float = Field(0.2, gt=0)
    entropy_coef: float = Field(0.005, ge=0)
    desired_kl: float = Field(0.01, gt=0)
    obs_normalization: bool = Field(True, description="rsl-rl's running normalization of actor and critic inputs")
    imitation_rounds: int = Field(0, ge=0, description=(
        "warm start before PPO: DAgger rounds of one episode per env, the first driven by the privileged teacher, "
        "later ones by the actor in a growing share of the envs; the teacher labels every visited state (0 = none)"))
    imitation_steps: int = Field(1000, ge=1, description=(
        "gradient steps on the aggregated imitation data per round: a fixed budget whatever the data size (a few "
        "passes over one round's data, 130 steps, left the closed-loop student at a third of the success that "
        "1000 steps gave on local wipe)"))
    imitation_batch_size: int = Field(2048, ge=1, description="samples per imitation gradient step")
    imitation_learning_rate: float = Field(1e-3, gt=0)
    critic_warmup_iterations: int = Field(0, ge=0, description=(
        "PPO iterations with the actor frozen after the warm start, so the first policy gradients use a fitted "
        "critic instead of undoing the imitation"))
    imitation_action_noise: float = Field(0.05, ge=0, description=(
        "std of the noise added to every executed action, so the data covers recoveries; of the order of the "
        "student's own action error (at 0.2 the teacher's labels answer the shaken states, and a local pickup "
        "student fit them 7x worse and succeeded 14 % after the first round, against 59 % at 0.05)"))
    torch_threads: int = Field(2, ge=1, description="torch threads for the PPO update (collection is physics-bound)")
