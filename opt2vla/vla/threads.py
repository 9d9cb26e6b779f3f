"""Torch's intra-op thread count for one block of work.

The CLI sets ``OMP_NUM_THREADS=1`` (physics workers are processes and threads of their own), which leaves torch one
thread; the VLA stages run alone and ask for their own count.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch


@contextmanager
def torch_threads(count: int) -> Iterator[None]:
    previous = torch.get_num_threads()
    torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(previous)
