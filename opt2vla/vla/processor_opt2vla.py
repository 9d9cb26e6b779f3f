"""The planner's LeRobot processors (``make_pre_post_processors`` finds them by this module's name, beside
``configuration_opt2vla``): batching and device placement only, since the policy normalizes its state and actions
itself with the statistics saved among its weights (``modeling_opt2vla``)."""

from __future__ import annotations

from typing import Any

from lerobot.processor import (
    AddBatchDimensionProcessorStep,
    DeviceProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    RenameObservationsProcessorStep,
)
from lerobot.processor.converters import policy_action_to_transition, transition_to_policy_action
from lerobot.utils.constants import POLICY_POSTPROCESSOR_DEFAULT_NAME, POLICY_PREPROCESSOR_DEFAULT_NAME

from opt2vla.vla.configuration_opt2vla import Opt2VlaConfig

Batch = dict[str, Any]


def make_opt2vla_vla_pre_post_processors(
    config: Opt2VlaConfig, dataset_stats: dict | None = None
) -> tuple[PolicyProcessorPipeline[Batch, Batch], PolicyProcessorPipeline[PolicyAction, PolicyAction]]:
    """(pre-processor, post-processor) for ``config``; ``dataset_stats`` is unused (the policy holds its own)."""
    pre = PolicyProcessorPipeline[Batch, Batch](
        steps=[RenameObservationsProcessorStep(rename_map={}), AddBatchDimensionProcessorStep(),
               DeviceProcessorStep(device=config.device)],
        name=POLICY_PREPROCESSOR_DEFAULT_NAME)
    post = PolicyProcessorPipeline[PolicyAction, PolicyAction](
        steps=[DeviceProcessorStep(device="cpu")], name=POLICY_POSTPROCESSOR_DEFAULT_NAME,
        to_transition=policy_action_to_transition, to_output=transition_to_policy_action)
    return pre, post
