"""The planner's LeRobot configuration (``--policy.type=opt2vla_vla``): a variant of Table II and the sizes of its
trainable parts. LeRobot finds the policy and its processors by this module's name: ``modeling_opt2vla`` and
``processor_opt2vla`` beside it (``lerobot.policies.factory``); the ``lerobot_policy_opt2vla`` distribution in
``plugins/`` imports this package so that ``lerobot-train`` discovers it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature
from lerobot.optim.optimizers import AdamWConfig

from opt2vla.vla.samples import ACTION_KEY, STATE_KEY, history_deltas
from schemas.dataset import CAMERA_KEY
from schemas.vla import CHUNK, TorqueInput, variant_spec

POLICY_TYPE = "opt2vla_vla"
ACTION_DIM = 14
STATE_DIM = 78


@PreTrainedConfig.register_subclass(POLICY_TYPE)
@dataclass
class Opt2VlaConfig(PreTrainedConfig):
    """A variant of Table II (``variant``) and the sizes of its trainable parts (see ``schemas.vla``)."""

    variant: str = "C7"
    torque_columns: list[int] = field(default_factory=lambda: list(range(64, 78)))
    width: int = 256
    heads: int = 4
    dit_layers: int = 4
    backbone_attention_layers: int = 1
    inference_steps: int = 4
    future_tokens: int = 4
    image_size: list[int] = field(default_factory=lambda: [128, 160])
    vision_grid: list[int] = field(default_factory=lambda: [2, 2])
    text_tokens: int = 16
    learning_rate: float = 3e-4
    weight_decay: float = 1e-5
    normalization_mapping: dict[str, NormalizationMode] = field(default_factory=lambda: {
        "STATE": NormalizationMode.MEAN_STD, "ACTION": NormalizationMode.MEAN_STD})

    def __post_init__(self) -> None:
        super().__post_init__()
        self.spec = variant_spec(self.variant)
        if self.width % self.heads:
            raise ValueError(f"width {self.width} is not a multiple of heads {self.heads}")
        if not self.input_features:
            self.input_features = {STATE_KEY: PolicyFeature(FeatureType.STATE, (STATE_DIM,)),
                                   CAMERA_KEY: PolicyFeature(FeatureType.VISUAL, (3, 240, 320))}
        if not self.output_features:
            self.output_features = {ACTION_KEY: PolicyFeature(FeatureType.ACTION, (ACTION_DIM,))}

    @property
    def observation_delta_indices(self) -> list[int]:
        """The frames LeRobot's loader reads of every observation feature (one list for all of them): the state
        history, then the next ``CHUNK`` frames, whose arm torques are the auxiliary head's target
        (``Opt2VlaPolicy.split_loader_batch`` separates the two)."""
        return [*history_deltas(self.spec.history).tolist(), *range(1, CHUNK + 1)]

    @property
    def action_delta_indices(self) -> list[int]:
        return list(range(CHUNK))

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(lr=self.learning_rate, weight_decay=self.weight_decay)

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        if STATE_KEY not in self.input_features:
            raise ValueError(f"the planner needs {STATE_KEY!r} among the input features")

    @property
    def kinematic_columns(self) -> list[int]:
        return [i for i in range(STATE_DIM) if i not in set(self.torque_columns)]

    def state_widths(self) -> tuple[int, int]:
        """(width of the vector GR00T's state encoder reads, width of the torque token's input; 0 without one)."""
        spec, n_kin, n_tau = self.spec, STATE_DIM - len(self.torque_columns), len(self.torque_columns)
        if spec.torque == TorqueInput.NONE:
            return n_kin * spec.history, 0
        if spec.torque == TorqueInput.STATE:
            return STATE_DIM * spec.history, 0
        return n_kin * spec.history, n_tau * spec.history
