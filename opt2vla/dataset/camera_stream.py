"""The chest camera as an episode's MCAP log carries it: H.264 (``foxglove.CompressedVideo``, one access unit per
message as Foxglove expects), or JPEG images (``foxglove.CompressedImage``) as an option.

H.264 costs a tenth of per-frame JPEG (a local release's MCAP logs were three quarters of its bytes as JPEG). The
encoder is libx264 through PyAV (the codec LeRobot's videos use, from the same wheel): no B-frames and no look-ahead
(``zerolatency``), so every frame comes out as one access unit at once and decode order is time order; a keyframe
about every second, each with its SPS/PPS repeated, so a viewer can start anywhere near a seek.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from fractions import Fraction

import av
import numpy as np
from PIL import Image

from schemas.dataset import CameraFormat

JPEG_QUALITY = 85
KEYFRAME_EVERY_S = 1.0
H264_OPTIONS = {"preset": "veryfast", "tune": "zerolatency", "crf": "23",
                "x264-params": "repeat-headers=1:threads=1"}
"""One thread: the recorder runs one encoder per simulation beside the physics and the renderer on 2 cores."""


@dataclass(frozen=True)
class CameraFrame:
    """One encoded camera frame at ``t_s``: a JPEG image or an H.264 access unit (Annex B)."""

    t_s: float
    data: bytes
    format: CameraFormat


def jpeg_bytes(image: np.ndarray) -> bytes:
    out = io.BytesIO()
    Image.fromarray(image).save(out, format="JPEG", quality=JPEG_QUALITY)
    return out.getvalue()


class CameraEncoder:
    """Encodes one camera's frames as they are rendered (``add``), so an episode keeps kilobytes, not images."""

    def __init__(self, fps: float, format: CameraFormat = "h264") -> None:
        if format not in ("h264", "jpeg"):
            raise ValueError(f"camera format {format!r} (allowed: h264, jpeg)")
        self.fps, self.format = fps, format
        self.frames: list[CameraFrame] = []
        self._codec: av.VideoCodecContext | None = None

    def _open(self, height: int, width: int) -> av.VideoCodecContext:
        codec = av.CodecContext.create("libx264", "w")
        codec.width, codec.height, codec.pix_fmt = width, height, "yuv420p"
        rate = Fraction(self.fps).limit_denominator(1000)
        codec.time_base, codec.framerate = 1 / rate, rate
        codec.gop_size = max(1, round(self.fps * KEYFRAME_EVERY_S))
        codec.max_b_frames = 0
        codec.options = dict(H264_OPTIONS)
        return codec

    def add(self, t_s: float, image: np.ndarray) -> None:
        """Encode an (H, W, 3) uint8 RGB image taken at ``t_s``."""
        if self.format == "jpeg":
            self.frames.append(CameraFrame(t_s, jpeg_bytes(image), "jpeg"))
            return
        if self._codec is None:
            self._codec = self._open(*image.shape[:2])
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="rgb24").reformat(format="yuv420p")
        frame.pts = len(self.frames)
        packets = self._codec.encode(frame)
        if len(packets) != 1:  # zerolatency without B-frames gives exactly one access unit per frame
            raise RuntimeError(f"the H.264 encoder gave {len(packets)} packets for frame {frame.pts}")
        self.frames.append(CameraFrame(t_s, bytes(packets[0]), "h264"))

    def close(self) -> list[CameraFrame]:
        """Flush and free the encoder; returns every frame."""
        if self._codec is not None:
            if self._codec.encode(None):
                raise RuntimeError("the H.264 encoder held frames back")
            self._codec = None
        return self.frames


def decode_h264(frames: list[CameraFrame]) -> list[np.ndarray]:
    """The RGB images of H.264 ``frames`` (a reader's check that every access unit decodes on its own order)."""
    codec = av.CodecContext.create("h264", "r")
    images = []
    for frame in [*frames, None]:
        for packet in codec.parse(b"" if frame is None else frame.data):
            images.extend(f.to_ndarray(format="rgb24") for f in codec.decode(packet))
    images.extend(f.to_ndarray(format="rgb24") for f in codec.decode(None))
    return images
