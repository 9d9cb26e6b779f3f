"""Keep third-party chatter out of the stages' run logs and the console, so a newcomer can read what a stage did.

Video encoding (LeRobot's writer, through PyAV) restores FFmpeg's default log callback after each file, and FFmpeg's
default level prints x264's statistics and every muxer notice (about 500 lines per local release); ``datasets``
draws a ``Map`` bar per episode it saves; the ONNX export of each controller logs four warnings about torchvision's
operator schemas and a deprecation of torch's own pytree API (none about our model). Errors still come through.
"""

from __future__ import annotations

import logging
import warnings

import av.logging
import datasets


def quiet_media_and_progress() -> None:
    """FFmpeg at its error level and no ``datasets`` progress bars, in the calling process (tasks run in pool
    workers, so each task calls it)."""
    av.logging.set_libav_level(av.logging.ERROR)
    datasets.disable_progress_bars()


def quiet_policy_export() -> None:
    """torch's ONNX exporter at its error level, and its pytree deprecation warning off, in the calling process."""
    logging.getLogger("torch.onnx").setLevel(logging.ERROR)
    warnings.filterwarnings("ignore", message=r"`isinstance\(treespec, LeafSpec\)` is deprecated",
                            category=FutureWarning)
