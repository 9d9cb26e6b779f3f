"""The VLA stages' thread count: set for the block, the caller's restored after it, also when the block fails."""

from __future__ import annotations

import pytest
import torch

from opt2vla.vla.threads import torch_threads
from schemas.vla import VlaTrainingConfig


def test_the_block_runs_on_the_asked_threads_and_the_callers_come_back() -> None:
    before = torch.get_num_threads()
    with torch_threads(before + 1):
        assert torch.get_num_threads() == before + 1
    assert torch.get_num_threads() == before
    with pytest.raises(RuntimeError), torch_threads(before + 1):
        raise RuntimeError("training failed")
    assert torch.get_num_threads() == before


def test_the_training_asks_for_both_cores_by_default() -> None:
    assert VlaTrainingConfig().torch_threads == 2
    with pytest.raises(ValueError, match="torch_threads"):
        VlaTrainingConfig(torch_threads=0)
