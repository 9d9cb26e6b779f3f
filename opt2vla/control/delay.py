"""Action delay (the paper's 0-20 ms): each environment applies the action issued a whole number of control
periods ago; right after a reset the delayed slots hold the first action."""

from __future__ import annotations

import numpy as np


class ActionDelay:
    def __init__(self, num_envs: int, max_delay_steps: int, dim: int):
        self.buffer = np.zeros((num_envs, max_delay_steps + 1, dim))
        self.delay = np.zeros(num_envs, dtype=int)

    def reset(self, ids: np.ndarray, delay_steps: np.ndarray, first_action: np.ndarray) -> None:
        if np.any(delay_steps >= self.buffer.shape[1]) or np.any(delay_steps < 0):
            raise ValueError(f"delays must be 0-{self.buffer.shape[1] - 1} control periods, got {delay_steps}")
        self.delay[ids] = delay_steps
        self.buffer[ids] = np.asarray(first_action)[:, None, :]

    def __call__(self, action: np.ndarray) -> np.ndarray:
        """Issue ``action`` (N, dim); return the actions to apply now."""
        self.buffer = np.roll(self.buffer, 1, axis=1)
        self.buffer[:, 0] = action
        return self.buffer[np.arange(len(self.delay)), self.delay]
