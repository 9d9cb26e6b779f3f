"""Shards written with LeRobot's writer (streaming encoding) load offline in LeRobot frame for frame, and LeRobot's
aggregation merges them in order."""

import numpy as np
import pyarrow.parquet as pq
import pytest

from opt2vla.dataset.lerobot_writer import G1_LAYOUT, aggregate, check_video_frames, load, write_episodes
from schemas.dataset import CAMERA_KEY, CAMERA_SHAPE


def _frames(n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    image = np.zeros((n, *CAMERA_SHAPE), dtype=np.uint8)
    for i in range(n):  # smooth content (h264-friendly) that changes per frame
        image[i, :, :, 0] = np.linspace(0, 255, CAMERA_SHAPE[1])[None, :]
        image[i, 40 + i: 80 + i, 100:160] = (20 * seed, 200, 60)
    return {"image": image, "observation.state": rng.normal(size=(n, 78)), "action": rng.normal(size=(n, 14)),
            "observation.ee_pos": rng.normal(size=(n, 12)), "observation.palm_force": rng.uniform(0, 20, (n, 2)),
            "observation.palm_contact": rng.integers(0, 2, (n, 2)).astype(float),
            "observation.palm_force_vec": rng.normal(size=(n, 6)), "observation.wrist_wrench": rng.normal(size=(n, 12)),
            "target_force_n": np.full((n, 1), 5.0)}


def test_shards_load_in_lerobot_and_aggregate_in_order(tmp_path):
    shards = [[(_frames(12, 1), "Pick up the box gently."), (_frames(9, 2), "Pick up the box strongly.")],
              [(_frames(10, 3), "Wipe the table with firm pressure.")]]
    roots = [write_episodes(eps, tmp_path / f"shard{k}", f"t/shard{k}", G1_LAYOUT) for k, eps in enumerate(shards)]
    merged = load(aggregate(roots, ["t/shard0", "t/shard1"], tmp_path / "merged", "t/merged"), "t/merged")
    episodes = [e for shard in shards for e in shard]
    assert merged.num_episodes == 3 and merged.num_frames == 31
    index = 0
    for frames, task in episodes:
        for i in range(len(frames["image"])):
            item = merged[index]
            np.testing.assert_allclose(item["observation.state"].numpy(), frames["observation.state"][i], rtol=1e-6)
            np.testing.assert_allclose(item["action"].numpy(), frames["action"][i], rtol=1e-6)
            assert item["task"] == task
            image = (item[CAMERA_KEY].permute(1, 2, 0).numpy() * 255).astype(np.float32)
            assert np.abs(image - frames["image"][i]).mean() < 4.0  # h264
            index += 1


def test_a_video_shorter_than_its_episode_is_refused(tmp_path):
    """The frame-count check that guards against the streaming encoder's dropped frames: an episode whose data
    claims one row more than its video holds is named."""
    root = write_episodes([(_frames(8, 1), "Pick up the box gently.")], tmp_path / "shard", "t/shard", G1_LAYOUT)
    check_video_frames(root)  # as written: every frame is there
    meta = next((root / "meta" / "episodes").rglob("*.parquet"))
    table = pq.read_table(meta)
    pq.write_table(table.set_column(table.schema.get_field_index("length"), "length",
                                    [[n + 1 for n in table["length"].to_pylist()]]), meta)
    with pytest.raises(ValueError, match="episode 0 has 9 rows but 8 frames"):
        check_video_frames(root)
