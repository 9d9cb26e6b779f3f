"""The GR00T (LeRobot v2.1) export of a small real v3.0 dataset, checked by LeRobot's own v2.1 -> v3.0 converter."""

from __future__ import annotations

import json
from pathlib import Path

import datasets
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

import opt2vla.dataset.gr00t_export as gr00t_export
from opt2vla.dataset.gr00t_export import MAX_VIDEO_MEAN_ABS_DIFF, export_v21, validate_v21_export

REPO_ID = "test/g1"
CAMERA = "observation.images.chest"
EPISODES = [(20, "Pick up the box gently."), (27, "Push the shelf."), (23, "Pick up the box gently.")]
MODALITY = {
    "state": {"joint_pos": {"start": 0, "end": 29}, "rest": {"start": 29, "end": 78}},
    "action": {"ee_target": {"start": 0, "end": 12}, "force_ref": {"start": 12, "end": 14}},
    "video": {"chest": {"original_key": CAMERA}},
    "annotation": {"human.task_description": {"original_key": "task_index"}},
}


@pytest.fixture(autouse=True)
def _datasets_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The converter and the loaders cache arrow files: keep them in the test's folder."""
    monkeypatch.setattr(datasets.config, "HF_DATASETS_CACHE", tmp_path / "hf_datasets")


@pytest.fixture(scope="module")
def v30_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three episodes (two tasks) of gradients with a moving square, random state/action, a force ramp."""
    root = tmp_path_factory.mktemp("release") / "v30"
    features = {
        CAMERA: {"dtype": "video", "shape": (240, 320, 3), "names": ["height", "width", "channels"]},
        "observation.state": {"dtype": "float32", "shape": (78,), "names": None},
        "action": {"dtype": "float32", "shape": (14,), "names": None},
        "target_force_n": {"dtype": "float32", "shape": (1,), "names": None},
    }
    dataset = LeRobotDataset.create(repo_id=REPO_ID, fps=50, features=features, root=root, robot_type="unitree_g1",
                                    use_videos=True, vcodec="h264")
    rng = np.random.default_rng(0)
    rows, cols = np.mgrid[0:240, 0:320]
    for episode, (length, task) in enumerate(EPISODES):
        for i in range(length):
            image = np.stack([cols * 255 // 319, rows * 255 // 239, np.full_like(rows, 60 * episode)], -1)
            image[100:140, 10 + 8 * i:50 + 8 * i] = 255
            dataset.add_frame({CAMERA: image.astype(np.uint8),
                               "observation.state": rng.standard_normal(78).astype(np.float32),
                               "action": rng.standard_normal(14).astype(np.float32),
                               "target_force_n": np.array([0.5 * i], np.float32), "task": task})
        dataset.save_episode()
    dataset.finalize()
    return root


def test_export_layout_and_round_trip(v30_root: Path, tmp_path: Path) -> None:
    out = export_v21(v30_root, tmp_path / "gr00t", MODALITY, REPO_ID)

    assert out == tmp_path / "gr00t" and not list(tmp_path.glob(".gr00t*"))  # no partial sibling left
    for episode in range(len(EPISODES)):
        assert (out / f"data/chunk-000/episode_{episode:06d}.parquet").is_file()
        assert (out / f"videos/chunk-000/{CAMERA}/episode_{episode:06d}.mp4").is_file()
    info = json.loads((out / "meta/info.json").read_text())
    assert info["codebase_version"] == "v2.1"
    assert (info["total_episodes"], info["total_frames"], info["total_tasks"]) == (3, 70, 2)
    assert (info["total_videos"], info["total_chunks"], info["chunks_size"], info["fps"]) == (3, 1, 1000, 50)
    assert info["data_path"] == gr00t_export.LEGACY_DATA_PATH and info["video_path"] == gr00t_export.LEGACY_VIDEO_PATH
    assert json.loads((out / "meta/modality.json").read_text()) == MODALITY
    jsonl = {name: [json.loads(line) for line in (out / f"meta/{name}.jsonl").read_text().splitlines()]
             for name in ("episodes", "tasks", "episodes_stats")}
    assert jsonl["episodes"][1] == {"episode_index": 1, "tasks": ["Push the shelf."], "length": 27}
    assert [task["task"] for task in jsonl["tasks"]] == ["Pick up the box gently.", "Push the shelf."]
    assert jsonl["episodes_stats"][2]["stats"]["target_force_n"]["max"] == [11.0]
    frames = pq.read_table(out / "data/chunk-000/episode_000001.parquet").to_pydict()
    assert frames["index"] == list(range(20, 47)) and frames["frame_index"] == list(range(27))

    report = validate_v21_export(out, v30_root, REPO_ID, tmp_path / "work")
    assert report == {"episodes": 3, "frames": 70, "max_state_abs_diff": 0.0, "max_video_mean_abs_diff": 0.0}


def test_reencoded_videos_pass_within_tolerance(v30_root: Path, tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """Where an episode does not start on a keyframe its video is re-encoded, with a small pixel error."""
    monkeypatch.setattr(gr00t_export, "_copy_episode_video", lambda *args: False)
    out = export_v21(v30_root, tmp_path / "gr00t", MODALITY, REPO_ID)
    report = validate_v21_export(out, v30_root, REPO_ID, tmp_path / "work")
    assert report["frames"] == 70 and 0.0 < report["max_video_mean_abs_diff"] <= MAX_VIDEO_MEAN_ABS_DIFF


def test_validate_names_the_corrupted_episode(v30_root: Path, tmp_path: Path) -> None:
    out = export_v21(v30_root, tmp_path / "gr00t", MODALITY, REPO_ID)
    path = out / "data/chunk-000/episode_000001.parquet"
    table = pq.read_table(path)
    state = table["observation.state"].combine_chunks()
    values = state.values.to_numpy().copy()
    values[3 * 78 + 5] += 0.25  # frame 3, joint 5
    column = table.schema.get_field_index("observation.state")
    corrupted = pa.FixedSizeListArray.from_arrays(pa.array(values), 78)
    pq.write_table(table.set_column(column, table.schema.field(column), corrupted), path)

    with pytest.raises(ValueError, match="episode 1 frame 3 key observation.state"):
        validate_v21_export(out, v30_root, REPO_ID, tmp_path / "work")


def test_export_refuses_a_non_empty_folder(v30_root: Path, tmp_path: Path) -> None:
    out = tmp_path / "gr00t"
    out.mkdir()
    (out / "keep.txt").write_text("mine")

    with pytest.raises(FileExistsError):
        export_v21(v30_root, out, MODALITY, REPO_ID)
    assert [p.name for p in out.iterdir()] == ["keep.txt"] and (out / "keep.txt").read_text() == "mine"
    assert not list(tmp_path.glob(".gr00t*"))
