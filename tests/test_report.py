"""The store's HTML report as a reader meets it: an overview with the latest release in numbers and a chest-camera
frame per skill, contents that link to every section, artifacts labelled with the preset that made them, settings in
words, the licence at the end, and a warning on evaluation folders made from another store's artifacts."""

from __future__ import annotations

import json
import re
from pathlib import Path

import av
import numpy as np
from PIL import Image

from opt2vla.provenance import stage_version
from opt2vla.report import write_report
from schemas.presets import get_preset
from storage import open_store, write_artifact
from storage.releases import RELEASE_STAGE, publish_release

EPISODES = [{"skill": "wipe", "band": "firm", "prompt": "Wipe the table firmly."},
            {"skill": "wipe", "band": "gentle", "prompt": "Wipe the table gently."},
            {"skill": "box_pickup", "band": "strong", "prompt": "Pick up the box strongly."}]
CARD = "# g1-x\n\nSome episodes.\n\n## Licence\n\nThe robot model is under BSD-3-Clause.\n"


def _video(path: Path, colour: tuple[int, int, int], frames: int = 5) -> None:
    with av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=50)
        stream.width, stream.height, stream.pix_fmt = 64, 48, "yuv420p"
        for _ in range(frames):
            image = np.zeros((48, 64, 3), dtype=np.uint8) + np.array(colour, dtype=np.uint8)
            container.mux(stream.encode(av.VideoFrame.from_ndarray(image, format="rgb24")))
        container.mux(stream.encode())


def _store(tmp_path: Path):
    store = open_store(str(tmp_path / "store"))
    local = get_preset("local")
    with write_artifact(store, stage="to_generation", code_version=stage_version("to_generation"),
                        config=local.to_generation["wipe"].model_dump(mode="json"), seed=0, upstream={}) as writer:
        writer.add_bytes("summary.md", b"# library\n")
    with write_artifact(store, stage=RELEASE_STAGE, code_version="test", config={"name": "g1-x"}, seed=0,
                        upstream={}) as writer:
        writer.add_bytes("README.md", CARD.encode())
        writer.add_bytes("meta/episodes.jsonl", "".join(json.dumps(e) + "\n" for e in EPISODES).encode())
        for index, colour in ((0, (200, 30, 30)), (2, (30, 30, 200))):
            _video(tmp_path / f"{index}.mp4", colour)
            writer.add_file(f"gr00t/videos/chunk-000/observation.images.chest/episode_{index:06d}.mp4",
                            tmp_path / f"{index}.mp4")
    publish_release(store, "g1-x", "v1", writer.digest, {"episodes": 3, "frames": 300, "bytes": 5e6,
                                                         "success_rate": 1.0, "fall_rate": 0.0,
                                                         "yield": {"wipe": 1.0, "box_pickup": 0.5}})
    return store


def test_the_report_opens_with_an_overview_and_camera_frames_and_ends_with_the_licence(tmp_path: Path) -> None:
    page = write_report(_store(tmp_path), tmp_path / "report").read_text()
    text = re.sub(r"<[^>]+>", " ", page)
    assert "g1-x@v1" in text and " 300 " in text and "5 MB" in text and "box_pickup 50%, wipe 100%" in text
    for anchor in ("overview", "to_generation", "fct_training", "release", "vla_training", "licences"):
        assert f"href='#{anchor}'" in page and f"id='{anchor}'" in page
    frames = re.findall(r"<img src='(release/[0-9a-f]{12}/frame_\w+\.jpg)'", page)
    assert sorted(Path(f).name for f in frames) == ["frame_box_pickup.jpg", "frame_wipe.jpg"]
    red, blue = (np.asarray(Image.open(tmp_path / "report" / f)).mean(axis=(0, 1)) for f in sorted(frames)[::-1])
    assert red[0] > 150 > red[2] and blue[2] > 150 > blue[0]  # each skill's own episode, decoded
    assert "Wipe the table firmly." in text  # the first wipe episode's prompt
    assert page.index("BSD-3-Clause") > page.index("id='vla_training'")  # the licence closes the page
    assert "(preset local)" in page and "solver / weights / com" in page  # labelled; settings in words


def test_an_evaluation_of_another_stores_artifacts_is_flagged(tmp_path: Path) -> None:
    store = _store(tmp_path)
    ours = tmp_path / "ours"
    ours.mkdir()
    release_digest = json.loads((tmp_path / "store" / "releases" / "g1-x" / "versions" / "v1.json").read_text())
    (ours / "provenance.json").write_text(json.dumps({"command": "opt2vla eval vla",
                                                      "digests": {"release": release_digest["digest"]}}))
    theirs = tmp_path / "theirs"
    theirs.mkdir()
    (theirs / "provenance.json").write_text(json.dumps({"command": "opt2vla eval forces",
                                                        "digests": {"wipe": {"FCT": "ab" * 32}}}))
    page = write_report(store, tmp_path / "report", [ours, theirs]).read_text()
    ours_part, theirs_part = page.split("id='results-ours'")[1].split("id='results-theirs'")
    assert "class='warning'" not in ours_part
    assert "class='warning'" in theirs_part and "abababababab" in theirs_part
