"""Configuration of the whole-body trajectory optimization (weights are named, units in the names)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class CostWeights(BaseModel):
    """Weights of the TO cost terms (the paper's Q, R, Q_f and the constraint penalties)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    hand_position: float = Field(1e3, gt=0, description="palm position tracking, per m^2")
    hand_orientation: float = Field(1e2, ge=0, description="palm orientation tracking, per rad^2")
    contact_force: float = Field(1e2, gt=0, description="prescribed hand contact force, per N^2")
    state: float = Field(1.0, gt=0, description="posture regularization towards the default state")
    base_orientation: float = Field(10.0, ge=0, description="extra weight on the base orientation")
    velocity: float = Field(1.0, ge=0, description="velocity regularization")
    torque: float = Field(1.0, ge=0, description="torque regularization, per (u / u_limit)^2")
    friction_cone: float = Field(1e4, ge=0, description="friction/wrench cone barrier")
    com: float = Field(1e3, ge=0, description="horizontal centre of mass over its standing position, per m^2")
    joint_limits: float = Field(1e4, ge=0, description="joint-limit barrier")
    terminal_velocity: float = Field(10.0, ge=0, description="extra weight on velocities at the last knot")


class TrajOptConfig(BaseModel):
    """Solver settings shared by every skill."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    knot_dt_s: float = Field(0.04, gt=0.005, le=0.1, description="time between knots (s)")
    max_iterations: int = Field(60, ge=1, le=1000)
    convergence_tolerance: float = Field(0.1, gt=0, description="solver stopping criterion (expected improvement)")
    hand_friction: float = Field(1.0, gt=0, le=2, description=(
        "friction coefficient assumed at the palms: the simulator's hand pads' (``HAND_PAD_FRICTION``, rubber on "
        "cardboard), so that what the TO judges carriable is what the simulator carries"))
    grip_margin: float = Field(1.2, ge=1.0, le=3.0, description=(
        "a carried box's grip must hold this multiple of the force that accelerates the box and bears its weight"))
    foot_friction: float = Field(0.6, gt=0, le=2, description="friction coefficient assumed at the feet")
    min_foot_normal_force_n: float = Field(20.0, ge=0, le=150, description=(
        "the least normal force each foot keeps (the wrench cone's floor): at 0 the 15 s wipes unloaded a foot at "
        "single knots and the last ones, at the cone's edge (4 of the local grid's 24 judged slipping)"))
    contact_gains: tuple[float, float] = Field(
        (200.0, 28.0), description=(
            "Baumgarte gains (Kp, Kd) holding a hand face on its surface (about critically damped; at 100, 20 the "
            "discretized push left the pushing hand 2 mm off its moving surface, at 400, 40 a light pickup unloaded a "
            "foot)"))
    weights: CostWeights = CostWeights()
