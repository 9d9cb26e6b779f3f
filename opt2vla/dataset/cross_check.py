"""Do a release's formats describe the same episodes? For every episode, its row in ``meta/episodes.jsonl``, its
LeRobot v3.0 frames (``lerobot/``), its GR00T v2.1 frames (``gr00t/``) and its MCAP log (``mcap/``, sampled at the
frame timestamps) must agree on the prompt, the target force, the measured palm force, the force reference, the
measured arm torques and, where the release has them, the palm force vectors and the wrist wrenches.

Each format is read straight from its files (Parquet columns, MCAP JSON messages), not through the loaders that
wrote them, so a writer that puts episodes in another order in one format is caught here. A format that is absent
(a pull of some formats only) is skipped, as is a field that one of two formats lacks (releases before the force
vectors); ``meta/episodes.jsonl`` is the reference every other format is checked against.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from mcap.reader import make_reader

from opt2vla.dataset.mcap_log import LOG_EPOCH_NS, PALMS, WRISTS
from opt2vla.dataset.mcap_metadata import read_episode_metadata
from opt2vla.robot import g1_constants as g1
from schemas.dataset import ACTION_PARTS

LABELS = ("prompt", "target_force_n")
"""Compared per episode."""
SIGNALS = ("palm_force", "force_ref", "arm_torque", "palm_force_vec", "wrist_wrench")
"""Compared per frame."""
ATOL, RTOL = 1e-4, 1e-5
"""Float tolerance: the Parquet columns are float32 copies of the MCAP's float64 values."""
_FORCE_REF = slice(sum(len(v) for k, v in ACTION_PARTS.items() if k != "force_ref"), None)
_ARM_TORQUE = slice(-len(g1.ARM_JOINT_NAMES), None)
_PARQUET_VECTORS = ("observation.state", "action", "observation.palm_force", "target_force_n",
                    "observation.palm_force_vec", "observation.wrist_wrench")
_MCAP_TOPICS = ("/palm_force", "/joint_states", "/contact_force", "/wrist_wrench")
_ARM_JOINTS = [g1.JOINT_NAMES.index(name) for name in g1.ARM_JOINT_NAMES]

Frames = dict[str, object]
"""One episode in one format: ``prompt`` (str), ``target_force_n`` (float), ``t_ms`` (F,) frame times in whole
milliseconds, and an (F, k) array per ``SIGNALS`` name the format holds."""


def cross_check_release(root: Path) -> list[str]:
    """Problems, one line each naming the episode, the formats and the field; [] when every present format agrees
    with ``meta/episodes.jsonl``."""
    rows_path = root / "meta" / "episodes.jsonl"
    if not rows_path.is_file():
        return [f"{rows_path} is missing: no episode list to check the formats against"]
    rows = [json.loads(line) for line in rows_path.read_text().splitlines() if line.strip()]
    problems = [f"meta/episodes.jsonl row {i} has episode_index {row.get('episode_index')}"
                for i, row in enumerate(rows) if row.get("episode_index") != i]
    formats: dict[str, dict[int, Frames]] = {}
    for name, folder, read in (("lerobot", root / "lerobot", _parquet_episodes),
                               ("gr00t", root / "gr00t", _parquet_episodes)):
        if folder.is_dir():
            formats[name] = dict(read(folder))
    if (root / "mcap").is_dir():
        formats["mcap"] = {i: _mcap_episode(path) for i, path in _mcap_files(root / "mcap")}
    for name, episodes in formats.items():
        if sorted(episodes) != list(range(len(rows))):
            problems.append(f"{name} holds episodes {_span(sorted(episodes))}, meta/episodes.jsonl "
                            f"{_span(list(range(len(rows))))}")
    for i, row in enumerate(rows):
        labels = {key: row.get(key) for key in LABELS}
        present = {name: episodes[i] for name, episodes in formats.items() if i in episodes}
        for name, frames in present.items():
            problems += [f"episode {i}: {name} {key} {frames[key]!r} != meta/episodes.jsonl {want!r}"
                         for key, want in labels.items() if not _same(frames[key], want)]
        problems += _compare_frames(i, present)
    return problems


def _same(a: object, b: object) -> bool:
    if isinstance(a, str) or isinstance(b, str) or a is None or b is None:
        return a == b
    return bool(np.isclose(float(a), float(b), rtol=RTOL, atol=ATOL))


def _compare_frames(episode: int, present: dict[str, Frames]) -> list[str]:
    """Every pair of formats against the first present one, on the frames they share in time."""
    names = list(present)
    problems = []
    for other in names[1:]:
        a, b = present[names[0]], present[other]
        shared, ia, ib = np.intersect1d(a["t_ms"], b["t_ms"], return_indices=True)
        if len(shared) < min(len(a["t_ms"]), len(b["t_ms"])):  # every 50 Hz frame is also a 200 Hz log row
            problems.append(f"episode {episode}: {names[0]} has {len(a['t_ms'])} frames, {other} "
                            f"{len(b['t_ms'])}, {len(shared)} at the same times")
        for key in (k for k in SIGNALS if k in a and k in b):
            diff = np.abs(np.asarray(a[key])[ia] - np.asarray(b[key])[ib])
            bad = diff > ATOL + RTOL * np.abs(np.asarray(b[key])[ib])
            if bad.any():
                frame = int(np.flatnonzero(bad.any(axis=1))[0])
                problems.append(f"episode {episode}: {key} differs between {names[0]} and {other} (up to "
                                f"{diff.max():.3g}; first at t = {shared[frame] / 1000:.2f} s)")
    return problems


def _parquet_episodes(root: Path) -> Iterator[tuple[int, Frames]]:
    """A LeRobot dataset's episodes (v3.0 chunked files or v2.1 per-episode files: the columns are the same)."""
    tasks = _tasks(root)
    files = sorted((root / "data").rglob("*.parquet"))
    if not files:
        return
    table = pa.concat_tables([pq.read_table(f) for f in files])
    columns = {name: table.column(name).to_numpy() for name in ("episode_index", "timestamp", "task_index")}
    vectors = {name: np.asarray(table.column(name).to_pylist(), dtype=float).reshape(table.num_rows, -1)
               for name in _PARQUET_VECTORS if name in table.column_names}
    for episode in np.unique(columns["episode_index"]):
        rows = np.flatnonzero(columns["episode_index"] == episode)
        rows = rows[np.argsort(columns["timestamp"][rows], kind="stable")]
        frames = {
            "prompt": tasks.get(int(columns["task_index"][rows[0]])),
            "target_force_n": float(vectors["target_force_n"][rows[0], 0]),
            "t_ms": np.round(columns["timestamp"][rows] * 1000).astype(int),
            "palm_force": vectors["observation.palm_force"][rows],
            "force_ref": vectors["action"][rows][:, _FORCE_REF],
            "arm_torque": vectors["observation.state"][rows][:, _ARM_TORQUE],
        }
        for key in ("palm_force_vec", "wrist_wrench"):
            if f"observation.{key}" in vectors:
                frames[key] = vectors[f"observation.{key}"][rows]
        yield int(episode), frames


def _tasks(root: Path) -> dict[int, str]:
    """task_index -> prompt: v3.0 keeps ``meta/tasks.parquet`` (the task as the pandas index), v2.1
    ``meta/tasks.jsonl``."""
    if (root / "meta" / "tasks.jsonl").is_file():
        rows = [json.loads(line) for line in (root / "meta" / "tasks.jsonl").read_text().splitlines() if line]
        return {int(r["task_index"]): r["task"] for r in rows}
    frame = pq.read_table(root / "meta" / "tasks.parquet").to_pandas()
    return {int(index): str(task) for task, index in zip(frame.index, frame["task_index"], strict=True)}


def _mcap_files(folder: Path) -> Iterator[tuple[int, Path]]:
    for path in sorted(folder.glob("episode_*.mcap")):
        yield int(path.stem.removeprefix("episode_")), path


def _mcap_episode(path: Path) -> Frames:
    """An episode MCAP's labels (its metadata) and its 200 Hz force and joint rows (``_MCAP_TOPICS``)."""
    labels = read_episode_metadata(path)
    rows: dict[str, list] = {topic: [] for topic in _MCAP_TOPICS}
    with open(path, "rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages(topics=list(_MCAP_TOPICS)):
            rows[channel.topic].append((round((message.log_time - LOG_EPOCH_NS) / 1e6), json.loads(message.data)))
    t_ms = [t for t, _ in rows["/palm_force"]]
    if any(rows[topic] and [t for t, _ in rows[topic]] != t_ms for topic in _MCAP_TOPICS):
        raise ValueError(f"{path}: the topics {', '.join(_MCAP_TOPICS)} are logged at different times")
    bodies = {topic: [body for _, body in rows[topic]] for topic in _MCAP_TOPICS}
    frames = {"prompt": labels.get("prompt"), "target_force_n": labels.get("target_force_n"),
              "t_ms": np.asarray(t_ms, dtype=int),
              "palm_force": _mcap_array(bodies["/palm_force"], lambda b: [b[p]["measured"] for p in PALMS]),
              "force_ref": _mcap_array(bodies["/palm_force"], lambda b: [b[p]["reference"] for p in PALMS]),
              "arm_torque": _mcap_array(bodies["/joint_states"], lambda b: np.asarray(b["effort"])[_ARM_JOINTS])}
    if bodies["/contact_force"]:
        frames["palm_force_vec"] = _mcap_array(bodies["/contact_force"],
                                               lambda b: [b[p][a] for p in PALMS for a in "xyz"])
    if bodies["/wrist_wrench"]:
        frames["wrist_wrench"] = _mcap_array(bodies["/wrist_wrench"], lambda b: [
            b[w][kind][a] for w in WRISTS for kind in ("force", "torque") for a in "xyz"])
    return frames


def _mcap_array(bodies: list[dict], values) -> np.ndarray:
    return np.asarray([values(body) for body in bodies], dtype=float).reshape(len(bodies), -1)


def _span(indices: list[int]) -> str:
    if not indices:
        return "none"
    return f"{indices[0]}..{indices[-1]} ({len(indices)})" if indices == list(range(indices[0], indices[-1] + 1)) \
        else f"{len(indices)} episodes"
