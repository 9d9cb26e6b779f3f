"""Fixed-length observation histories (joint positions, actions) for N environments.

The paper fills history that does not exist yet (right after a reset) with the first sample, not zeros.
"""

from __future__ import annotations

import numpy as np


class History:
    def __init__(self, num_envs: int, length: int, dim: int):
        self.buffer = np.zeros((num_envs, length, dim))

    def reset(self, ids: np.ndarray, first: np.ndarray) -> None:
        """Fill the histories of ``ids`` with their first sample ``first`` (len(ids), dim)."""
        self.buffer[ids] = np.asarray(first)[:, None, :]

    def push(self, sample: np.ndarray) -> None:
        """Append the newest sample (N, dim); the oldest drops out."""
        self.buffer = np.roll(self.buffer, -1, axis=1)
        self.buffer[:, -1] = sample

    def flat(self) -> np.ndarray:
        """(N, length * dim), oldest first."""
        return self.buffer.reshape(self.buffer.shape[0], -1)
