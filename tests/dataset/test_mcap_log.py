"""The episode MCAP read back with the stock mcap reader and protobuf decoder, as Foxglove would."""

import dataclasses
import io
import json
from datetime import UTC, datetime
from pathlib import Path

import mujoco
import numpy as np
import pytest
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from PIL import Image

from opt2vla.dataset import mcap_log
from opt2vla.dataset.camera_frame import chest_camera_mount
from opt2vla.dataset.camera_stream import CameraEncoder, CameraFrame, decode_h264
from opt2vla.dataset.mcap_log import (
    EE_NAMES,
    JSON_DECIMALS,
    LOG_EPOCH_NS,
    TARGETS_EVERY,
    ControlLog,
    read_topics,
    relabel_episode_mcap,
    write_episode_mcap,
)
from opt2vla.dataset.mcap_metadata import read_episode_metadata, release_metadata

STEPS, JOINTS, FRAMES = 40, 29, 10
BODIES = ("pelvis", "torso_link", "left_hip_pitch_link")
METADATA = {"skill": "box_pickup", "target_force_n": 8.0, "episode": 11, "fell": False, "force_mae_n": None,
            "scene": {"box_mass_kg": 1.0}, "appearance": [0.1, 0.2]}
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
        palm_force_vec=rng.normal(size=(STEPS, 2, 3)),
        wrist_wrench=rng.normal(size=(STEPS, 2, 6)),
        body_names=BODIES,
        body_pos=rng.normal(size=(STEPS, len(BODIES), 3)),
        body_quat=quat / np.linalg.norm(quat, axis=-1, keepdims=True),
    )


def _images() -> list[np.ndarray]:
    """A bright square moving over a gradient: frames a video codec must tell apart."""
    y, x = np.mgrid[0:24, 0:32]
    images = []
    for i in range(FRAMES):
        image = np.stack([x * 8, y * 10, np.full_like(x, 40 * (i % 6))], -1).astype(np.uint8)
        image[4:12, 2 + 2 * i: 10 + 2 * i] = 250
        images.append(image)
    return images


def _camera(format: str = "h264") -> list[CameraFrame]:
    encoder = CameraEncoder(fps=50, format=format)
    for i, image in enumerate(_images()):
        encoder.add(i * 0.02, image)
    return encoder.close()


@pytest.fixture(scope="module")
def episode(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, ControlLog, list[CameraFrame]]:
    log, camera = _log(), _camera()
    path = write_episode_mcap(tmp_path_factory.mktemp("mcap") / "episode.mcap", log, camera, METADATA)
    return path, log, camera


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
    assert by_encoding["protobuf"] == {"foxglove.CompressedVideo", "foxglove.FrameTransforms", "foxglove.SceneUpdate"}
    json_topics = {c.topic for c in summary.channels.values() if c.message_encoding == "json"}
    assert json_topics == {"/joint_states", "/command", "/palm_force", "/contact_force", "/wrist_wrench"}
    assert read_topics(path) == {
        "/joint_states": STEPS,
        "/command": STEPS,
        "/palm_force": STEPS,
        "/contact_force": STEPS,
        "/wrist_wrench": STEPS,
        "/tf": STEPS // 4,
        "/targets": STEPS // 4,
        "/camera/chest": FRAMES,
    }


def _r(values) -> object:
    """What the JSON topics hold: the log's values to ``JSON_DECIMALS``."""
    return np.round(np.asarray(values, dtype=float), JSON_DECIMALS).tolist()


def test_json_channels_round_trip(episode):
    path, log, _ = episode
    k = 17
    log_time, joints = _json_messages(path, "/joint_states")[k]
    assert log_time == LOG_EPOCH_NS + round(log.t_s[k] * 1e9)
    assert joints["timestamp"] == {"sec": log_time // 10**9, "nsec": log_time % 10**9}
    assert joints["name"] == list(log.joint_names)
    assert joints["position"] == _r(log.joint_pos[k])
    assert joints["velocity"] == _r(log.joint_vel[k])
    assert joints["effort"] == _r(log.joint_torque[k])
    assert np.abs(np.array(joints["effort"]) - log.joint_torque[k]).max() <= 0.5 * 10**-JSON_DECIMALS

    _, command = _json_messages(path, "/command")[k]
    assert command["frame_id"] == "world"
    assert command["ee_target"]["right_foot"] == dict(zip("xyz", _r(log.ee_target[k, 3]), strict=True))
    assert command["force_ref"] == {"left_palm": _r(log.force_ref[k, 0]), "right_palm": _r(log.force_ref[k, 1])}

    _, force = _json_messages(path, "/palm_force")[k]
    assert force["right_palm"] == {"measured": _r(log.palm_force[k, 1]), "reference": _r(log.force_ref[k, 1])}

    _, contact = _json_messages(path, "/contact_force")[k]
    assert contact["frame_id"] == "world"
    assert contact["left_palm"] == dict(zip("xyz", _r(log.palm_force_vec[k, 0]), strict=True))
    _, wrench = _json_messages(path, "/wrist_wrench")[k]
    assert wrench["right_wrist"] == {"force": dict(zip("xyz", _r(log.wrist_wrench[k, 1, :3]), strict=True)),
                                     "torque": dict(zip("xyz", _r(log.wrist_wrench[k, 1, 3:]), strict=True))}


def test_tf_converts_quaternions_and_adds_ee_frames(episode):
    path, log, _ = episode
    k = 9 * TARGETS_EVERY  # /tf goes out every TARGETS_EVERY-th step
    log_time, message = _proto_messages(path, "/tf")[k // TARGETS_EVERY]
    transforms = {t.child_frame_id: t for t in message.transforms}
    ee_frames = {f"{kind}_{ee}" for ee in EE_NAMES for kind in ("target", "measured")}
    assert set(transforms) == set(BODIES) | ee_frames | {"chest_camera_optical"}
    assert {t.parent_frame_id for t in message.transforms if t.child_frame_id != "chest_camera_optical"} == {"world"}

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
    assert [t for t, _ in messages] == [LOG_EPOCH_NS + round(log.t_s[k] * 1e9) for k in range(0, STEPS, 4)]
    (entity,) = messages[3][1].entities
    assert entity.frame_id == "world"
    assert [(s.pose.position.x, s.pose.position.y, s.pose.position.z) for s in entity.spheres] == [
        tuple(p) for p in log.ee_target[12]
    ]


def test_the_camera_is_h264_one_access_unit_per_message_and_every_frame_decodes(episode):
    path, _, camera = episode
    messages = _proto_messages(path, "/camera/chest")
    assert [(t, video.data) for t, video in messages] == [(LOG_EPOCH_NS + round(f.t_s * 1e9), f.data) for f in camera]
    assert {(video.format, video.frame_id) for _, video in messages} == {("h264", "chest_camera_optical")}
    assert all(video.timestamp.ToNanoseconds() == t for t, video in messages)
    decoded = decode_h264([CameraFrame(0.0, video.data, "h264") for _, video in messages])
    assert len(decoded) == FRAMES and decoded[0].shape == (24, 32, 3)
    for original, image in zip(_images(), decoded, strict=True):  # lossy, but the same picture
        assert np.abs(original.astype(int) - image.astype(int)).mean() < 12
    assert _keyframes(camera)[0] == 0  # the stream opens with a keyframe and its headers


def test_jpeg_camera_is_an_option(tmp_path):
    camera = _camera("jpeg")
    path = write_episode_mcap(tmp_path / "jpeg.mcap", _log(), camera, METADATA)
    [(_, image), *_] = _proto_messages(path, "/camera/chest")
    assert (image.format, image.frame_id) == ("jpeg", "chest_camera_optical")
    assert Image.open(io.BytesIO(image.data)).size == (32, 24)
    with pytest.raises(ValueError, match="several formats"):
        write_episode_mcap(tmp_path / "mixed.mcap", _log(), [*camera, *_camera("h264")], METADATA)


def _keyframes(frames: list[CameraFrame]) -> list[int]:
    """The frames holding an IDR slice (NAL type 5), each of which must carry its SPS (type 7) with it."""
    def types(data: bytes) -> set[int]:
        return {part[0] & 0x1F for part in data.split(b"\x00\x00\x01")[1:] if part}
    found = [k for k, f in enumerate(frames) if 5 in types(f.data)]
    assert all(7 in types(frames[k].data) for k in found)
    return found


def test_a_keyframe_about_every_second():
    encoder = CameraEncoder(fps=10)
    y, x = np.mgrid[0:24, 0:32]
    for i in range(25):
        encoder.add(i * 0.1, np.stack([x * 8, y * 10, (x + y + i) % 256], -1).astype(np.uint8))
    frames = encoder.close()
    assert _keyframes(frames) == [0, 10, 20]
    assert len(decode_h264(frames[10:])) == 15  # a viewer that seeks to a keyframe decodes from there


def test_same_episode_same_bytes(episode, tmp_path):
    path, log, camera = episode
    again = write_episode_mcap(tmp_path / "again.mcap", log, camera, METADATA)
    assert again.read_bytes() == path.read_bytes()


@pytest.mark.parametrize(
    ("field", "value", "metadata"),
    [
        ("joint_vel", np.zeros((STEPS, JOINTS - 1)), METADATA),
        ("body_quat", np.zeros((STEPS, len(BODIES), 3)), METADATA),
        ("t_s", -np.ones(STEPS), METADATA),
        ("metadata", None, {"seed": np.int64(3)}),
    ],
)
def test_invalid_input_raises_before_writing(tmp_path, field, value, metadata):
    log = _log() if value is None else dataclasses.replace(_log(), **{field: value})
    with pytest.raises(ValueError, match=field):
        write_episode_mcap(tmp_path / "bad.mcap", log, _camera(), metadata)
    assert list(tmp_path.iterdir()) == []


def test_failed_write_keeps_previous_file_and_no_temp(tmp_path, monkeypatch):
    path = write_episode_mcap(tmp_path / "episode.mcap", _log(), _camera(), METADATA)
    before = path.read_bytes()

    def crash(self):
        raise OSError("disk full")

    monkeypatch.setattr(mcap_log.Writer, "finish", crash)
    with pytest.raises(OSError, match="disk full"):
        write_episode_mcap(path, _log(), _camera(), METADATA)
    assert list(tmp_path.iterdir()) == [path]
    assert path.read_bytes() == before


class _JsonDecoderFactory(McapDecoderFactory):
    def decoder_for(self, message_encoding, schema):
        return json.loads if message_encoding == "json" else None


def _all_messages(path: Path) -> list[tuple[str, int, object]]:
    """(topic, log time, decoded message) of every message in file order: protobuf decoded, JSON parsed."""
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory(), _JsonDecoderFactory()])
        return [(channel.topic, message.log_time, decoded)
                for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False)]


def _frame_ids(message: object) -> set[str]:
    """Every frame a message names: ``frame_id`` fields at any depth (protobuf or JSON), and transform parents."""
    if isinstance(message, dict):
        found = {message["frame_id"]} if "frame_id" in message else set()
        return found.union(*(_frame_ids(v) for v in message.values()))
    if isinstance(message, list):
        return set().union(*(_frame_ids(v) for v in message))
    if hasattr(message, "ListFields"):
        found = set()
        for descriptor, value in message.ListFields():
            if descriptor.name in ("frame_id", "parent_frame_id", "child_frame_id"):
                found.add(value)
            elif descriptor.message_type is not None:
                for item in value if descriptor.is_repeated else [value]:
                    found |= _frame_ids(item)
        return found
    return set()


def test_every_frame_id_is_a_frame_on_tf_under_world(episode):
    path, _, _ = episode
    messages = _all_messages(path)
    parent = {t.child_frame_id: t.parent_frame_id for topic, _, m in messages if topic == "/tf" for t in m.transforms}
    on_tf = set(parent) | set(parent.values())
    used = set().union(*(_frame_ids(m) for topic, _, m in messages if topic != "/tf"))
    assert {"world", "chest_camera_optical"} <= used
    assert used <= on_tf
    for frame in on_tf:  # each frame reaches the root: Foxglove's 3D panel can place it
        while frame != "world":
            frame = parent[frame]


def test_chest_camera_frame_is_optical_on_the_torso(episode):
    path, _, _ = episode
    _, message = _proto_messages(path, "/tf")[0]
    (camera,) = [t for t in message.transforms if t.child_frame_id == "chest_camera_optical"]
    assert camera.parent_frame_id == "torso_link"
    mount = chest_camera_mount()
    assert (camera.translation.x, camera.translation.y, camera.translation.z) == tuple(mount.translation)
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, [camera.rotation.w, camera.rotation.x, camera.rotation.y, camera.rotation.z])
    x_image_right, y_image_down, z_view = rotation.reshape(3, 3).T
    # The camera looks forward and 45 degrees down from the chest, image right is the robot's right (-y).
    np.testing.assert_allclose(z_view, [np.sqrt(0.5), 0.0, -np.sqrt(0.5)], atol=1e-9)
    np.testing.assert_allclose(x_image_right, [0.0, -1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(y_image_down, np.cross(z_view, x_image_right), atol=1e-9)


def test_log_times_start_at_the_documented_epoch_and_never_decrease(episode):
    path, log, _ = episode
    times = [t for _, t, _ in _all_messages(path)]
    assert LOG_EPOCH_NS == int(datetime(2025, 1, 1, tzinfo=UTC).timestamp()) * 10**9
    assert times[0] == LOG_EPOCH_NS and times == sorted(times)
    assert times[-1] == LOG_EPOCH_NS + round(log.t_s[-1] * 1e9)


def test_metadata_keys_and_types(episode):
    path, _, _ = episode
    with open(path, "rb") as stream:
        records = {r.name: r.metadata for r in make_reader(stream).iter_metadata()}
    assert set(records) == {"episode", "episode_types"}
    assert records["episode"]["skill"] == "box_pickup"  # a string once, not JSON-quoted
    assert records["episode"]["target_force_n"] == "8.0" and records["episode"]["fell"] == "false"
    assert records["episode_types"] == {"skill": "string", "target_force_n": "number", "episode": "integer",
                                        "fell": "boolean", "force_mae_n": "null", "scene": "object",
                                        "appearance": "array", "log_epoch_utc": "string"}
    assert read_episode_metadata(path) == {**METADATA, "log_epoch_utc": "2025-01-01T00:00:00Z"}


def test_release_relabel_names_the_global_and_the_per_skill_index(episode, tmp_path):
    path, _, _ = episode
    released = relabel_episode_mcap(path, tmp_path / "episode_000035.mcap",
                                    release_metadata({"episode_index": 35, **METADATA}))
    metadata = read_episode_metadata(released)
    assert (metadata["episode_index"], metadata["skill_episode_index"]) == (35, 11) and "episode" not in metadata
    assert {k: v for k, v in metadata.items() if "episode" not in k} == {
        **{k: v for k, v in METADATA.items() if k != "episode"}, "log_epoch_utc": "2025-01-01T00:00:00Z"}
    with open(path, "rb") as a, open(released, "rb") as b:
        original, copied = make_reader(a), make_reader(b)
        assert [(c.topic, m.log_time, m.sequence, m.data) for _, c, m in original.iter_messages()] == [
            (c.topic, m.log_time, m.sequence, m.data) for _, c, m in copied.iter_messages()]
        assert [(s.name, s.data) for s in original.get_summary().schemas.values()] == [
            (s.name, s.data) for s in copied.get_summary().schemas.values()]
    assert read_topics(released) == read_topics(path)
