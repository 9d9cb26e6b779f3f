"""The stages' media and progress chatter stays out of their logs: FFmpeg's encoder statistics and muxer notices
(which LeRobot's video encoding lets through after each file) and the ``datasets`` Map bars."""

import subprocess
import sys

import pytest

ENCODE = """
import sys
from pathlib import Path
import numpy as np
from PIL import Image
from lerobot.datasets.video_utils import encode_video_frames
if sys.argv[2] == "quiet":
    from tasks.quiet import quiet_media_and_progress
    quiet_media_and_progress()
folder = Path(sys.argv[1])
for i in range(6):
    Image.fromarray(np.full((32, 32, 3), 40 * i, np.uint8)).save(folder / f"frame-{i:06d}.png")
encode_video_frames(folder, folder / "out.mp4", fps=10, vcodec="h264")
encode_video_frames(folder, folder / "again.mp4", fps=10, vcodec="h264")
import datasets
datasets.Dataset.from_dict({"x": list(range(5))}).map(lambda row: row)
"""


@pytest.mark.parametrize("mode", ["default", "quiet"])
def test_encoding_a_video_prints_no_ffmpeg_statistics_once_quiet(tmp_path, mode):
    run = subprocess.run([sys.executable, "-c", ENCODE, str(tmp_path), mode], capture_output=True, text=True,
                         timeout=300, check=True)
    assert (tmp_path / "again.mp4").stat().st_size > 0
    chatter = run.stderr + run.stdout
    if mode == "default":  # what the stages printed before: the test can fail
        assert "libx264" in chatter and "Map" in chatter
    else:
        assert "libx264" not in chatter and "Map" not in chatter, chatter[-2000:]
