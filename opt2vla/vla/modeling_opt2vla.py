"""The torque-aware VLA planner as a LeRobot policy: frozen encoders, trainable connectors, and LeRobot's own
GR00T N1.5 flow-matching action model.

What is GR00T's and what is ours:

* the action model is ``lerobot.policies.groot``'s :class:`FlowmatchingActionHead` (its backbone-output LayerNorm
  and self-attention, the state encoder, the DiT, Beta(1.5, 1) time sampling, Euler steps at inference), fed with
  our own backbone tokens instead of the Eagle VLM's; one change, for speed only: its category-specific linear
  layers take a single-embodiment fast path (:func:`_one_embodiment_linear`);
* the DiT interleaves self-attention over its own sequence (every second block) with the cross-attention to the
  backbone tokens, as GR00T N1.5 configures it. LeRobot's default is cross-attention only, under which every token
  of (state, torque, future tokens, actions) attends to the backbone alone and the state and torque tokens never
  reach the actions: planners trained that way predicted bit-identical chunks for any state history;
* connectors: one linear projection per encoder (vision tokens, text tokens) into the action model's width;
* the dedicated torque token (C6-C8) is composed into the head, not re-implemented: its state encoder is wrapped
  by :class:`StateAndTorqueEncoder`, which encodes the kinematic history with GR00T's category-specific MLP and the
  torque history with a separate MLP, returning two tokens where GR00T returns one, so the head's sequence becomes
  (state, torque, future tokens, actions);
* the auxiliary head (C1, C3, C5, C7, C8) reads the DiT's output at the action tokens (captured by a forward hook,
  the head's ``forward`` returns only its loss) and predicts the future measured arm torques over the chunk, loss
  weight 0.1, training only.

The DiT and the backbone self-attention attend to every backbone token (they take no mask), so prompts are padded
with zero tokens to a fixed length.

Normalization statistics (mean/std of state and action, from the release's ``meta/stats.json``) are buffers of the
policy, saved with its weights. The frozen encoders of the T-H variants are not saved (they are rebuilt from the
installed wheels); C8's trained encoders are.
"""

from __future__ import annotations

from collections import deque
from unittest import mock

import numpy as np
import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import nn

from opt2vla.vla.configuration_opt2vla import ACTION_DIM, POLICY_TYPE, STATE_DIM, Opt2VlaConfig
from opt2vla.vla.encoders import TEXT_DIM, VISION_DIM, TextEncoder, VisionEncoder
from opt2vla.vla.samples import ACTION_KEY, STATE_KEY, TEXT_TOKENS_KEY, VISION_TOKENS_KEY
from schemas.dataset import CAMERA_KEY
from schemas.vla import AUX_LOSS_WEIGHT, CHUNK, TorqueInput

STD_FLOOR = 1e-3


class StateAndTorqueEncoder(nn.Module):
    """GR00T's state encoder plus a dedicated torque encoder: (B, 1, kin + tau) -> (B, 2, width)."""

    def __init__(self, state_encoder: nn.Module, kinematic_width: int, torque_width: int, width: int):
        super().__init__()
        self.state_encoder = state_encoder
        self.kinematic_width = kinematic_width
        self.torque_encoder = nn.Sequential(nn.Linear(torque_width, width), nn.SiLU(), nn.Linear(width, width))

    def forward(self, x: torch.Tensor, cat_ids: torch.Tensor) -> torch.Tensor:
        state = self.state_encoder(x[..., :self.kinematic_width], cat_ids)
        return torch.cat([state, self.torque_encoder(x[..., self.kinematic_width:])], dim=1)


def _one_embodiment_linear():
    """GR00T's ``CategorySpecificLinear`` with a fast path for one embodiment: ``W[cat_ids]`` gathers a weight
    matrix per sample (B copies) and its backward scatters them back, ~40 % of a training step on this CPU; with a
    single category the same product is one matmul on ``W[0]``. Same parameters and state-dict keys."""
    from lerobot.policies.groot.action_head.flow_matching_action_head import CategorySpecificLinear

    class OneEmbodimentLinear(CategorySpecificLinear):
        def forward(self, x: torch.Tensor, cat_ids: torch.Tensor) -> torch.Tensor:
            if self.num_categories == 1:
                return x @ self.W[0] + self.b[0]
            return super().forward(x, cat_ids)

    return CategorySpecificLinear, OneEmbodimentLinear


def _action_head(config: Opt2VlaConfig):
    from lerobot.policies.groot.action_head.flow_matching_action_head import (
        FlowmatchingActionHead,
        FlowmatchingActionHeadConfig,
    )

    kinematic_width, torque_width = config.state_widths()
    head_dim = config.width // config.heads
    head_config = FlowmatchingActionHeadConfig(
        add_pos_embed=True, action_dim=ACTION_DIM, action_horizon=CHUNK, max_state_dim=kinematic_width,
        input_embedding_dim=config.width, backbone_embedding_dim=config.width, hidden_size=config.width,
        max_num_embodiments=1, num_target_vision_tokens=config.future_tokens,
        num_inference_timesteps=config.inference_steps, max_seq_len=CHUNK, use_vlln=True,
        diffusion_model_cfg={"num_attention_heads": config.heads, "attention_head_dim": head_dim,
                             "output_dim": config.width, "num_layers": config.dit_layers, "dropout": 0.0,
                             "final_dropout": False, "cross_attention_dim": config.width,
                             "interleave_self_attention": True},
        vl_self_attention_cfg={"num_attention_heads": config.heads, "attention_head_dim": head_dim,
                               "num_layers": config.backbone_attention_layers, "dropout": 0.0,
                               "final_dropout": False})
    # the head prints its parameter counts; under Prefect's print-to-log a redirected stdout would not hide them
    with mock.patch("builtins.print", lambda *args, **kwargs: None):
        head = FlowmatchingActionHead(head_config)
    slow, fast = _one_embodiment_linear()
    for module in head.modules():
        if type(module) is slow:
            module.__class__ = fast
    if torque_width:
        head.state_encoder = StateAndTorqueEncoder(head.state_encoder, kinematic_width, torque_width, config.width)
    return head


class Opt2VlaPolicy(PreTrainedPolicy):
    config_class = Opt2VlaConfig
    name = POLICY_TYPE

    def __init__(self, config: Opt2VlaConfig, dataset_stats: dict[str, dict[str, np.ndarray]] | None = None,
                 dataset_meta: object | None = None):
        """``dataset_stats``: mean and std of the state and the action (a release's ``meta/stats.json``), the
        normalization buffers. ``dataset_meta`` is accepted because LeRobot's ``make_policy`` passes it; the planner
        reads nothing else of it."""
        super().__init__(config)
        self.config = config
        self.spec = config.spec
        self.vision_proj = nn.Linear(VISION_DIM, config.width)
        self.text_proj = nn.Linear(TEXT_DIM, config.width)
        self.head = _action_head(config)
        n_tau = len(config.torque_columns)
        self.aux_head = nn.Linear(config.width, n_tau) if self.spec.aux else None
        self._dit_output: torch.Tensor | None = None
        self.head.model.register_forward_hook(self._keep_dit_output)
        for key, dim in ((STATE_KEY, STATE_DIM), (ACTION_KEY, ACTION_DIM)):
            stats = None if dataset_stats is None else dataset_stats[key]
            mean = torch.zeros(dim) if stats is None else torch.as_tensor(stats["mean"], dtype=torch.float32)
            std = torch.ones(dim) if stats is None else torch.as_tensor(stats["std"], dtype=torch.float32)
            self.register_buffer(f"{key.replace('.', '_')}_mean", mean.reshape(dim))
            self.register_buffer(f"{key.replace('.', '_')}_std", std.reshape(dim).clamp_min(STD_FLOOR))
        self._encoders: dict[str, nn.Module] = {}
        self._text_cache: dict[str, torch.Tensor] = {}
        if self.spec.train_backbone:
            self.vision_encoder, self.text_encoder = self._build_encoders()
        self._queue: deque[torch.Tensor] = deque(maxlen=CHUNK)

    # --- encoders ---------------------------------------------------------------------------------------------
    def _build_encoders(self) -> tuple[VisionEncoder, TextEncoder]:
        c = self.config
        return VisionEncoder(tuple(c.image_size), tuple(c.vision_grid)), TextEncoder(c.text_tokens)

    def encoders(self) -> tuple[VisionEncoder, TextEncoder]:
        """The encoders (trained submodules in C8; frozen, built on first use and never saved, otherwise)."""
        if self.spec.train_backbone:
            return self.vision_encoder, self.text_encoder
        if not self._encoders:
            vision, text = self._build_encoders()
            self._encoders = {"vision": vision.eval().requires_grad_(False),
                              "text": text.eval().requires_grad_(False)}
        return self._encoders["vision"], self._encoders["text"]

    def _tokens(self, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
        """Vision and text tokens: the cached features when the batch has them, else the encoders' outputs."""
        if VISION_TOKENS_KEY in batch and TEXT_TOKENS_KEY in batch:
            return batch[VISION_TOKENS_KEY], batch[TEXT_TOKENS_KEY]
        vision, text = self.encoders()
        if self.spec.train_backbone:
            with torch.set_grad_enabled(self.training):
                return vision(batch[CAMERA_KEY]), text(list(batch["task"]))
        with torch.no_grad():
            return vision(batch[CAMERA_KEY]), torch.cat([self._prompt_tokens(p) for p in batch["task"]])

    def _prompt_tokens(self, prompt: str) -> torch.Tensor:
        """A frozen text encoder's tokens of one prompt, computed once (a closed loop repeats its prompt)."""
        if prompt not in self._text_cache:
            self._text_cache[prompt] = self.encoders()[1]([prompt])
        return self._text_cache[prompt]

    # --- the action model's inputs ----------------------------------------------------------------------------
    def _keep_dit_output(self, _module, _inputs, output) -> None:
        self._dit_output = output

    def _normalize(self, x: torch.Tensor, key: str) -> torch.Tensor:
        prefix = key.replace(".", "_")
        return (x - getattr(self, f"{prefix}_mean")) / getattr(self, f"{prefix}_std")

    def _state_vector(self, state: torch.Tensor) -> torch.Tensor:
        """(B, H, 78) raw history -> (B, 1, width) the head's state input, as the variant reads it."""
        s = self._normalize(state[:, -self.spec.history:], STATE_KEY)
        kin = s[..., self.config.kinematic_columns].flatten(1)
        if self.spec.torque == TorqueInput.NONE:
            return kin[:, None]
        if self.spec.torque == TorqueInput.STATE:
            return s.flatten(1)[:, None]
        return torch.cat([kin, s[..., self.config.torque_columns].flatten(1)], dim=1)[:, None]

    def _inputs(self, batch: dict):
        from transformers.feature_extraction_utils import BatchFeature

        vision, text = self._tokens(batch)
        tokens = torch.cat([self.vision_proj(vision.float()), self.text_proj(text.float())], dim=1)
        state = self._state_vector(batch[STATE_KEY].float())
        ids = torch.zeros(len(state), dtype=torch.long, device=state.device)
        backbone = BatchFeature(data={"backbone_features": tokens,
                                      "backbone_attention_mask": torch.ones(tokens.shape[:2], dtype=torch.bool)})
        return backbone, {"state": state, "embodiment_id": ids}

    # --- LeRobot's policy interface ---------------------------------------------------------------------------
    def get_optim_params(self) -> list[nn.Parameter]:
        return [p for p in self.parameters() if p.requires_grad]

    def reset(self) -> None:
        self._queue.clear()

    def split_loader_batch(self, batch: dict) -> dict:
        """A batch as LeRobot's loader gives it (``lerobot-train``: every observation feature at
        ``config.observation_delta_indices``, i.e. the history then the next ``CHUNK`` frames) -> the history, the
        current image and the future arm torques this policy trains on. Other batches are returned as they are."""
        n = self.spec.history
        state = batch[STATE_KEY]
        if "future_torque" in batch or state.shape[1] != n + CHUNK:
            return batch
        out = {**batch, STATE_KEY: state[:, :n], "future_torque": state[:, n:, self.config.torque_columns],
               "future_torque_is_pad": batch[f"{STATE_KEY}_is_pad"][:, n:]}
        if CAMERA_KEY in batch and batch[CAMERA_KEY].ndim == 5:
            out[CAMERA_KEY] = batch[CAMERA_KEY][:, n - 1]
        return out

    def forward(self, batch: dict) -> tuple[torch.Tensor, dict]:
        """Flow-matching loss (+ 0.1 x future-torque loss for the aux variants) on one batch (the factory's
        :func:`opt2vla.vla.samples.make_batch`, or LeRobot's loader's, see :meth:`split_loader_batch`)."""
        from transformers.feature_extraction_utils import BatchFeature

        batch = self.split_loader_batch(batch)
        backbone, action_input = self._inputs(batch)
        action = self._normalize(batch[ACTION_KEY].float(), ACTION_KEY)
        mask = (~batch["action_is_pad"])[..., None].expand_as(action).float()
        flow = self.head(backbone, BatchFeature(data={**action_input, "action": action, "action_mask": mask}))["loss"]
        info = {"flow_loss": flow.item()}
        loss = flow
        if self.aux_head is not None:
            predicted = self.aux_head(self._dit_output[:, -CHUNK:])
            columns = self.config.torque_columns
            target = (batch["future_torque"].float() - self.observation_state_mean[columns]) / \
                self.observation_state_std[columns]
            keep = (~batch["future_torque_is_pad"])[..., None].float()
            aux = ((predicted - target) ** 2 * keep).sum() / (keep.sum() * len(columns)).clamp_min(1.0)
            info["aux_loss"] = aux.item()
            loss = loss + AUX_LOSS_WEIGHT * aux
        return loss, info

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict, **kwargs) -> torch.Tensor:
        """(B, 16, 14) future actions in dataset units (end-effector targets in m, force references in N)."""
        from transformers.feature_extraction_utils import BatchFeature

        backbone, action_input = self._inputs(batch)
        chunk = self.head.get_action(backbone, BatchFeature(data=action_input))["action_pred"]
        return chunk * self.action_std + self.action_mean

    @torch.no_grad()
    def select_action(self, batch: dict, **kwargs) -> torch.Tensor:
        """The next action (B, 14), predicting a new chunk when the queued one is used up."""
        if not self._queue:
            self._queue.extend(self.predict_action_chunk(batch).transpose(0, 1))
        return self._queue.popleft()
