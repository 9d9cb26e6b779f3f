"""The VLA planner's variants (the paper's Table II, C0-C8) and training settings."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from pydantic import BaseModel, ConfigDict, Field, field_validator

from schemas.errors import ConfigError


class TorqueInput(StrEnum):
    NONE = "none"
    STATE = "state"  # concatenated to the state vector, through GR00T's state encoder
    TOKEN = "token"  # a dedicated torque encoder: one extra token in the action model's sequence


@dataclass(frozen=True)
class VariantSpec:
    """One row of Table II: state-history length, how the torque enters, the auxiliary future-torque head, and
    whether the vision-language backbone trains too ("Full") or stays frozen ("T-H")."""

    history: int
    torque: TorqueInput
    aux: bool
    train_backbone: bool = False


VARIANTS: dict[str, VariantSpec] = {
    "C0": VariantSpec(1, TorqueInput.NONE, aux=False),
    "C1": VariantSpec(1, TorqueInput.NONE, aux=True),
    "C2": VariantSpec(1, TorqueInput.STATE, aux=False),
    "C3": VariantSpec(1, TorqueInput.STATE, aux=True),
    "C4": VariantSpec(10, TorqueInput.STATE, aux=False),
    "C5": VariantSpec(10, TorqueInput.STATE, aux=True),
    "C6": VariantSpec(10, TorqueInput.TOKEN, aux=False),
    "C7": VariantSpec(10, TorqueInput.TOKEN, aux=True),
    "C8": VariantSpec(10, TorqueInput.TOKEN, aux=True, train_backbone=True),
}
"""C7 is the paper's default planner."""
HISTORY_SPACING_FRAMES = 10
"""Ten-sample histories at 200 ms spacing: every 10th frame of the 50 Hz dataset."""
CHUNK = 16
"""Future dataset-rate actions (50 Hz) predicted per inference."""
AUX_LOSS_WEIGHT = 0.1
"""The future-torque loss weight (TA-VLA's beta)."""


def variant_spec(name: str) -> VariantSpec:
    if name not in VARIANTS:
        raise ConfigError(f"unknown VLA variant {name!r} (allowed: {', '.join(VARIANTS)})")
    return VARIANTS[name]


class VlaModelConfig(BaseModel):
    """Sizes of the trainable parts, chosen for 2 CPU cores (GR00T N1.5's head is width 1536 with 16 DiT layers)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    width: int = Field(256, ge=16, description="the action model's token width (DiT inner dim)")
    heads: int = Field(4, ge=1, description="attention heads; width must be a multiple")
    dit_layers: int = Field(4, ge=2, description="DiT blocks, cross-attention and self-attention alternating: at "
                            "least one of each, or the state and torque tokens cannot reach the actions")
    backbone_attention_layers: int = Field(1, ge=1, description="self-attention over the backbone tokens")
    inference_steps: int = Field(4, ge=1, description="Euler steps of the flow at inference")
    image_size: tuple[int, int] = Field((128, 160), description="(height, width) the chest image is resized to")
    vision_tokens: tuple[int, int] = Field((2, 2), description="the vision feature map is pooled to this grid")
    text_tokens: int = Field(16, ge=1, description="prompt tokens (padded with zeros, cut beyond)")


class VlaTrainingConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    variants: tuple[str, ...] = ("C0", "C7")
    steps: int = Field(300, ge=1)
    batch_size: int = Field(32, ge=1)
    learning_rate: float = Field(3e-4, gt=0)
    weight_decay: float = Field(1e-5, ge=0)
    validation_fraction: float = Field(0.15, ge=0, lt=1, description="episodes held out (seeded split)")
    eval_every: int = Field(50, ge=1, description="steps between validation passes")
    seed: int = 0
    torch_threads: int = Field(2, ge=1, description="torch threads of the features step and of each training (they "
                               "run one at a time and use both cores)")
    model: VlaModelConfig = VlaModelConfig()
    seeds: dict[str, int] = Field(default_factory=dict, description=(
        "training seeds per variant (default one: ``seed``); a variant with n trains seed, seed + 1, … as rows "
        "``C7``, ``C7@1``, …, and the closed loop reports the mean over them"))

    def artifact_config(self, variant: str) -> dict:
        """The config a variant's ``vla_training`` artifact is keyed on (``tasks/vla.py``): these settings without
        the lists of variants and seeds, plus the variant."""
        return {"variant": variant, **self.model_dump(mode="json", exclude={"variants", "seeds"})}

    def runs(self, variants: tuple[str, ...] | list[str] | None = None) -> list[str]:
        """Every planner to train and score, as its row name: ``C7`` trained with ``seed``, ``C7@1``, ``C7@2`` …
        with the further seeds ``seeds`` asks of it."""
        names = []
        for variant in variants or self.variants:
            variant_spec(variant)
            names += [variant, *(f"{variant}@{self.seed + k}" for k in range(1, self.seeds.get(variant, 1)))]
        return names

    def run(self, name: str) -> tuple[str, VlaTrainingConfig]:
        """A row name of :meth:`runs` -> its variant and these settings with its training seed."""
        variant, _, seed = name.partition("@")
        variant_spec(variant)
        return variant, self if not seed else self.model_copy(update={"seed": int(seed)})

    @field_validator("seeds")
    @classmethod
    def _known_seeded(cls, seeds: dict[str, int]) -> dict[str, int]:
        for name, count in seeds.items():
            if name not in VARIANTS or count < 1:
                raise ValueError(f"seeds: {name!r}: {count} (allowed: a variant of {', '.join(VARIANTS)} and >= 1)")
        return seeds

    @field_validator("variants")
    @classmethod
    def _known(cls, variants: tuple[str, ...]) -> tuple[str, ...]:
        for name in variants:
            if name not in VARIANTS:
                raise ValueError(f"unknown VLA variant {name!r} (allowed: {', '.join(VARIANTS)})")
        return variants
