"""The frozen text encoder: per-token embeddings, zero-padded, and nothing on the console (its library's
deprecation warnings reached the factory's output)."""

from __future__ import annotations

import logging

import torch

from opt2vla.vla.encoders import TEXT_DIM, TextEncoder


def test_prompts_become_padded_token_embeddings_without_a_warning(caplog) -> None:
    with caplog.at_level(logging.WARNING):
        tokens = TextEncoder(max_tokens=16)(["Pick up the box gently.", "Wipe the table strongly, please."])
    assert tokens.shape == (2, 16, TEXT_DIM)
    assert torch.all(tokens[0, -1] == 0) and torch.any(tokens[1, 8] != 0)  # the shorter prompt is padded
    assert [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING] == []
