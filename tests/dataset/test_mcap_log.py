"""The episode MCAP read back with the stock mcap reader and protobuf decoder, as Foxglove would."""

import dataclasses
import io
import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from PIL import Image

from opt2vla.dataset import mcap_log
from opt2vla.dataset.mcap_log import EE_NAMES, ControlLog, read_topics, write_episode_mcap

STEPS, JOINTS, FRAMES = 40, 29, 10
BODIES = ("pelvis", "torso_link", "left_hip_pitch_link")
METADATA = {"task": "box_pickup", "force_n": "8.0"}
PROTO_TOPICS = ["/camera/chest", "/tf", "/targets"]


def _log() -> ControlLog:
    rng = np.random.default_rng(0)
    quat = rng.normal(size=(STEPS, len(BODIES), 4))
    return ControlLog(
        t_s=np.arange(STEPS) * 0.005,
        joint_names=tuple(f"joint_{j}" for j in range(JOINTS)),
        joint_pos=rng.normal(size=(STEPS, JOINTS)),
        joint_vel=rng.normal(size=(STEPS, JOINTS)),
        joint_torque=rng.normal(size=(STEPS, JOINTS)),
        ee_target=rng.normal(size=(STEPS, 4, 3)),
        ee_pos=rng.normal(size=(STEPS, 4, 3)),
        force_ref=rng.uniform(0, 20, size=(STEPS, 2)),
        palm_force=rng.uniform(0, 20, size=(STEPS, 2)),
        body_names=BODIES,
        body_pos=rng.normal(size=(STEPS, len(BODIES), 3)),
        body_quat=quat / np.linalg.norm(quat, axis=-1, keepdims=True),
    )


def _jpegs() -> list[tuple[float, bytes]]:
    frames = []
    for i in range(FRAMES):
        pixels = np.full((24, 32, 3), 20 * i, dtype=np.uint8)
        buffer = io.BytesIO()
        Image.fromarray(pixels).save(buffer, format="JPEG")
        frames.append((i * 0.02, buffer.getvalue()))
    return frames


@pytest.fixture(scope="module")
def episode(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, ControlLog, list[tuple[float, bytes]]]:
    log, jpegs = _log(), _jpegs()
    path = write_episode_mcap(tmp_path_factory.mktemp("mcap") / "episode.mcap", log, jpegs, METADATA)
    return path, log, jpegs


def _json_messages(path: Path, topic: str) -> list[tuple[int, dict]]:
    with open(path, "rb") as stream:
        return [(m.log_time, json.loads(m.data)) for _, _, m in make_reader(stream).iter_messages(topics=[topic])]


def _proto_messages(path: Path, topic: str) -> list[tuple[int, object]]:
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        return [(m.log_time, proto) for _, _, m, proto in reader.iter_decoded_messages(topics=[topic])]


def test_schemas_and_counts(episode):
    path, _, _ = episode
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    by_encoding = {"protobuf": set(), "jsonschema": set()}
    for schema in summary.schemas.values():
        by_encoding[schema.encoding].add(schema.name)
    assert by_encoding["protobuf"] == {"foxglove.CompressedImage", "foxglove.FrameTransforms", "foxglove.SceneUpdate"}
    json_topics = {c.topic for c in summary.channels.values() if c.message_encoding == "json"}
    assert json_topics == {"/joint_states", "/command", "/palm_force"}
    assert read_topics(path) == {
        "/joint_states": STEPS,
        "/command": STEPS,
        "/palm_force": STEPS,
        "/tf": STEPS,
        "/targets": STEPS // 4,
        "/camera/chest": FRAMES,
    }


def test_json_channels_round_trip(episode):
    path, log, _ = episode
    k = 17
    log_time, joints = _json_messages(path, "/joint_states")[k]
    assert log_time == round(log.t_s[k] * 1e9)
    assert joints["timestamp"] == {"sec": 0, "nsec": log_time}
    assert joints["name"] == list(log.joint_names)
    assert joints["position"] == log.joint_pos[k].tolist()
    assert joints["velocity"] == log.joint_vel[k].tolist()
    assert joints["effort"] == log.joint_torque[k].tolist()

    _, command = _json_messages(path, "/command")[k]
    assert command["ee_target"]["right_foot"] == dict(zip("xyz", log.ee_target[k, 3].tolist(), strict=True))
    assert command["force_ref"] == {"left_palm": log.force_ref[k, 0], "right_palm": log.force_ref[k, 1]}

    _, force = _json_messages(path, "/palm_force")[k]
    assert force["right_palm"] == {"measured": log.palm_force[k, 1], "reference": log.force_ref[k, 1]}


def test_tf_converts_quaternions_and_adds_ee_frames(episode):
    path, log, _ = episode
    k = 9
    log_time, message = _proto_messages(path, "/tf")[k]
    transforms = {t.child_frame_id: t for t in message.transforms}
    assert set(transforms) == set(BODIES) | {f"{kind}_{ee}" for ee in EE_NAMES for kind in ("target", "measured")}
    assert {t.parent_frame_id for t in message.transforms} == {"world"}

    torso = transforms["torso_link"]
    w, x, y, z = log.body_quat[k, 1]
    assert (torso.rotation.x, torso.rotation.y, torso.rotation.z, torso.rotation.w) == (x, y, z, w)
    assert (torso.translation.x, torso.translation.y, torso.translation.z) == tuple(log.body_pos[k, 1])
    assert torso.timestamp.ToNanoseconds() == log_time

    target = transforms["target_left_palm"]
    assert (target.translation.x, target.translation.y, target.translation.z) == tuple(log.ee_target[k, 0])
    assert (target.rotation.x, target.rotation.y, target.rotation.z, target.rotation.w) == (0.0, 0.0, 0.0, 1.0)
    measured = transforms["measured_right_foot"].translation
    assert (measured.x, measured.y, measured.z) == tuple(log.ee_pos[k, 3])


def test_targets_are_spheres_every_fourth_step(episode):
    path, log, _ = episode
    messages = _proto_messages(path, "/targets")
    assert [t for t, _ in messages] == [round(log.t_s[k] * 1e9) for k in range(0, STEPS, 4)]
    (entity,) = messages[3][1].entities
    assert entity.frame_id == "world"
    assert [(s.pose.position.x, s.pose.position.y, s.pose.position.z) for s in entity.spheres] == [
        tuple(p) for p in log.ee_target[12]
    ]


def test_jpegs_round_trip(episode):
    path, _, jpegs = episode
    messages = _proto_messages(path, "/camera/chest")
    assert [(t, image.data) for t, image in messages] == [(round(t * 1e9), data) for t, data in jpegs]
    image = messages[0][1]
    assert (image.format, image.frame_id) == ("jpeg", "chest_camera")
    assert Image.open(io.BytesIO(image.data)).size == (32, 24)


def test_metadata_record(episode):
    path, _, _ = episode
    with open(path, "rb") as stream:
        records = list(make_reader(stream).iter_metadata())
    assert [(r.name, r.metadata) for r in records] == [("episode", METADATA)]


def test_same_episode_same_bytes(episode, tmp_path):
    path, log, jpegs = episode
    again = write_episode_mcap(tmp_path / "again.mcap", log, jpegs, METADATA)
    assert again.read_bytes() == path.read_bytes()


@pytest.mark.parametrize(
    ("field", "value", "metadata"),
    [
        ("joint_vel", np.zeros((STEPS, JOINTS - 1)), METADATA),
        ("body_quat", np.zeros((STEPS, len(BODIES), 3)), METADATA),
        ("t_s", -np.ones(STEPS), METADATA),
        ("metadata", None, {"force_n": 8.0}),
    ],
)
def test_invalid_input_raises_before_writing(tmp_path, field, value, metadata):
    log = _log() if value is None else dataclasses.replace(_log(), **{field: value})
    with pytest.raises(ValueError, match=field):
        write_episode_mcap(tmp_path / "bad.mcap", log, _jpegs(), metadata)
    assert list(tmp_path.iterdir()) == []


def test_failed_write_keeps_previous_file_and_no_temp(tmp_path, monkeypatch):
    path = write_episode_mcap(tmp_path / "episode.mcap", _log(), _jpegs(), METADATA)
    before = path.read_bytes()

    def crash(self):
        raise OSError("disk full")

    monkeypatch.setattr(mcap_log.Writer, "finish", crash)
    with pytest.raises(OSError, match="disk full"):
        write_episode_mcap(path, _log(), _jpegs(), METADATA)
    assert list(tmp_path.iterdir()) == [path]
    assert path.read_bytes() == before
