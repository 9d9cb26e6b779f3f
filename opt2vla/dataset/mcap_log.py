"""One robot episode as an MCAP file that Foxglove opens natively.

Control-rate signals go out as JSON with a JSON schema (plottable without generated code); images, frames and
target spheres use the foxglove protobuf schemas, which Foxglove's Image and 3D panels understand. Every frame a
message names is on ``/tf``: the robot bodies, the commanded and measured end effectors and the chest camera's
optical frame (+z along the view, +x right, +y down in the image), one tree rooted at ``world``; ``/command`` names
its frame. Log and publish times (and the messages' timestamps) are ``LOG_EPOCH_NS`` + ``t_s``: every episode starts
at the documented epoch ``LOG_EPOCH_UTC``, so the same episode always gives the same bytes and Foxglove shows a real
date. Metadata: ``opt2vla.dataset.mcap_metadata``.

Over 300 lines on purpose: the writer, the release relabelling and the reader share the channel and schema table.
"""

from __future__ import annotations

import importlib.util
import json
import os
import secrets
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.CompressedVideo_pb2 import CompressedVideo
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import build_file_descriptor_set

from opt2vla.dataset import mcap_metadata
from opt2vla.dataset.camera_frame import CameraMount, chest_camera_mount
from opt2vla.dataset.camera_stream import CameraFormat, CameraFrame

EE_NAMES = ("left_palm", "right_palm", "left_foot", "right_foot")
"""Order of the end-effector axis of ``ee_target`` / ``ee_pos``."""
PALMS = ("left_palm", "right_palm")
"""Order of the force axis of ``force_ref`` / ``palm_force`` / ``palm_force_vec``."""
WRISTS = ("left_wrist", "right_wrist")
"""Order of the wrist axis of ``wrist_wrench``."""
TARGETS_EVERY = 4
"""``/targets`` and ``/tf`` go out every 4th control step: 50 Hz (the camera's rate) is plenty for a 3D view, and
the transforms at 200 Hz were half of a log's bytes."""
JSON_DECIMALS = 5
"""JSON signals are rounded to 1e-5 (rad, m, N, N m): full float reprs doubled the log for digits no sensor has."""
TARGET_DIAMETER_M = 0.05
WORLD_FRAME = "world"
LOG_EPOCH_UTC = "2025-01-01T00:00:00Z"
"""Log time of every episode's first step (MCAP log times are ns since the Unix epoch; 0 would show as 1970)."""
LOG_EPOCH_NS = int(datetime.fromisoformat(LOG_EPOCH_UTC).replace(tzinfo=UTC).timestamp()) * 1_000_000_000

# Proto3 leaves an unset ``w`` at 0, a zero quaternion rather than the identity, so it is always written.
_IDENTITY = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
_TARGET_COLOR = Color(r=1.0, g=0.45, b=0.0, a=0.9)


@dataclass(frozen=True, eq=False)  # eq=False: fields are arrays, so generated == / hash would be meaningless
class ControlLog:
    """One episode at controller rate (200 Hz), T steps; world frame, MuJoCo conventions (quaternions w, x, y, z).
    ``camera``: where the images were taken (its parent must be one of ``body_names``)."""

    t_s: np.ndarray  # (T,) seconds from episode start
    joint_names: tuple[str, ...]  # J names (29 on the G1)
    joint_pos: np.ndarray  # (T, J) rad
    joint_vel: np.ndarray  # (T, J) rad/s
    joint_torque: np.ndarray  # (T, J) N m
    ee_target: np.ndarray  # (T, 4, 3) commanded end-effector targets, EE_NAMES order
    ee_pos: np.ndarray  # (T, 4, 3) measured end-effector positions
    force_ref: np.ndarray  # (T, 2) commanded palm normal forces N, PALMS order
    palm_force: np.ndarray  # (T, 2) measured palm normal forces N
    palm_force_vec: np.ndarray  # (T, 2, 3) measured contact force on each hand N, world frame
    wrist_wrench: np.ndarray  # (T, 2, 6) wrist F/T sensors: force N and torque N m, hand frame
    body_names: tuple[str, ...]  # B robot bodies
    body_pos: np.ndarray  # (T, B, 3) world positions
    body_quat: np.ndarray  # (T, B, 4) world orientations w, x, y, z
    camera: CameraMount = field(default_factory=chest_camera_mount)


def _timestamp_schema() -> dict[str, Any]:
    return {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}


def _object_schema(**properties: dict[str, Any]) -> dict[str, Any]:
    return {"type": "object", "properties": {"timestamp": _timestamp_schema(), **properties}}


_NUMBER = {"type": "number"}
_NUMBERS = {"type": "array", "items": _NUMBER}
_XYZ = {"type": "object", "properties": {axis: _NUMBER for axis in "xyz"}}
_MEASURED_REFERENCE = {"type": "object", "properties": {"measured": _NUMBER, "reference": _NUMBER}}

_JSON_CHANNELS: dict[str, tuple[str, dict[str, Any]]] = {
    "/joint_states": (
        "opt2vla.JointStates",
        _object_schema(
            name={"type": "array", "items": {"type": "string"}}, position=_NUMBERS, velocity=_NUMBERS, effort=_NUMBERS
        ),
    ),
    "/command": (
        "opt2vla.Command",
        _object_schema(
            frame_id={"type": "string", "const": WORLD_FRAME, "description": "frame of ee_target"},
            ee_target={"type": "object", "properties": {name: _XYZ for name in EE_NAMES},
                       "description": "commanded end-effector positions (m) in the world frame (the dataset's "
                                      "action has them in the pelvis frame)"},
            force_ref={"type": "object", "properties": {name: _NUMBER for name in PALMS},
                       "description": "commanded palm normal forces (N)"},
        ),
    ),
    "/palm_force": ("opt2vla.PalmForce", _object_schema(**{name: _MEASURED_REFERENCE for name in PALMS})),
    "/contact_force": (
        "opt2vla.ContactForce",
        _object_schema(frame_id={"type": "string", "const": WORLD_FRAME},
                       **{name: {**_XYZ, "description": "force on the hand (N)"} for name in PALMS}),
    ),
    "/wrist_wrench": (
        "opt2vla.WristWrench",
        _object_schema(**{name: {"type": "object", "properties": {"force": _XYZ, "torque": _XYZ},
                                 "description": "F/T sensor at the wrist: force (N), torque (N m), hand frame"}
                          for name in WRISTS}),
    ),
}
CAMERA_TOPIC = "/camera/chest"
_CAMERA_MESSAGES: dict[CameraFormat, type] = {"h264": CompressedVideo, "jpeg": CompressedImage}
_PROTO_CHANNELS: dict[str, type] = {
    "/tf": FrameTransforms,
    "/targets": SceneUpdate,
}


def _camera_format(camera: list[CameraFrame]) -> CameraFormat:
    formats = {frame.format for frame in camera}
    if len(formats) > 1:
        raise ValueError(f"camera: frames of several formats ({', '.join(sorted(formats))}) in one log")
    return formats.pop() if formats else "h264"


def _validate(log: ControlLog, camera: list[CameraFrame]) -> None:
    """Raise ValueError naming the first bad field, before any file exists (mcap's own errors are opaque)."""
    t = np.asarray(log.t_s)
    if t.ndim != 1:
        raise ValueError(f"t_s: expected shape (T,), got {t.shape}")
    if not (np.all(np.isfinite(t)) and np.all(t >= 0)):
        raise ValueError("t_s: times must be finite and >= 0 (MCAP log times are unsigned)")
    steps, joints, bodies = len(t), len(log.joint_names), len(log.body_names)
    expected = {
        "joint_pos": (steps, joints),
        "joint_vel": (steps, joints),
        "joint_torque": (steps, joints),
        "ee_target": (steps, len(EE_NAMES), 3),
        "ee_pos": (steps, len(EE_NAMES), 3),
        "force_ref": (steps, len(PALMS)),
        "palm_force": (steps, len(PALMS)),
        "palm_force_vec": (steps, len(PALMS), 3),
        "wrist_wrench": (steps, len(WRISTS), 6),
        "body_pos": (steps, bodies, 3),
        "body_quat": (steps, bodies, 4),
    }
    for name, shape in expected.items():
        actual = np.shape(getattr(log, name))
        if actual != shape:
            raise ValueError(f"{name}: expected shape {shape}, got {actual}")
    _camera_format(camera)
    for frame in camera:
        if not (np.isfinite(frame.t_s) and frame.t_s >= 0):
            raise ValueError(f"camera: frame time {frame.t_s} must be finite and >= 0")
    if log.camera.parent_frame_id not in log.body_names:
        raise ValueError(f"camera: parent frame {log.camera.parent_frame_id!r} is not one of the logged bodies")


def _compression() -> CompressionType:
    """zstd if its module is installed, else lz4, else none (mcap's Writer.start raises for a missing codec)."""
    for module, compression in (("zstandard", CompressionType.ZSTD), ("lz4", CompressionType.LZ4)):
        if importlib.util.find_spec(module) is not None:
            return compression
    return CompressionType.NONE


def _floats(array: np.ndarray) -> Any:
    """Nested Python floats: one ``tolist`` per array is far cheaper than converting element by element."""
    return np.asarray(array, dtype=float).tolist()


def _rounded(array: np.ndarray) -> Any:
    """`_floats` rounded to ``JSON_DECIMALS`` (for the JSON topics)."""
    return np.round(np.asarray(array, dtype=float), JSON_DECIMALS).tolist()


def _to_ns(t_s: float) -> int:
    """Log time of a time from the episode start."""
    return LOG_EPOCH_NS + round(t_s * 1e9)


def _json(ns: int, body: dict[str, Any]) -> bytes:
    stamp = {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}
    return json.dumps({"timestamp": stamp, **body}, separators=(",", ":")).encode()


def _stamp(ns: int) -> Timestamp:
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def _messages(log: ControlLog, camera_frames: list[CameraFrame]) -> list[tuple[int, str, bytes]]:
    """Every message as (log time ns, topic, payload); numpy goes to Python lists once per array."""
    times = [_to_ns(t) for t in _floats(log.t_s)]
    names = list(log.joint_names)
    pos, vel, tau = _rounded(log.joint_pos), _rounded(log.joint_vel), _rounded(log.joint_torque)
    ee_target, ee_pos = _floats(log.ee_target), _floats(log.ee_pos)
    command_target = _rounded(log.ee_target)
    force_ref, palm_force = _rounded(log.force_ref), _rounded(log.palm_force)
    palm_force_vec, wrist_wrench = _rounded(log.palm_force_vec), _rounded(log.wrist_wrench)
    body_pos, body_quat = _floats(log.body_pos), _floats(log.body_quat)
    ee_frames = [(f"target_{name}", f"measured_{name}") for name in EE_NAMES]
    camera = log.camera
    camera_translation = Vector3(**dict(zip("xyz", _floats(camera.translation), strict=True)))
    w, x, y, z = _floats(camera.rotation)
    camera_rotation = Quaternion(x=x, y=y, z=z, w=w)

    out: list[tuple[int, str, bytes]] = []
    for k, ns in enumerate(times):
        joints = {"name": names, "position": pos[k], "velocity": vel[k], "effort": tau[k]}
        out.append((ns, "/joint_states", _json(ns, joints)))
        targets = {name: dict(zip("xyz", p, strict=True)) for name, p in zip(EE_NAMES, command_target[k],
                                                                               strict=True)}
        command = {"frame_id": WORLD_FRAME, "ee_target": targets,
                   "force_ref": dict(zip(PALMS, force_ref[k], strict=True))}
        out.append((ns, "/command", _json(ns, command)))
        forces = {
            name: {"measured": m, "reference": r} for name, m, r in zip(PALMS, palm_force[k], force_ref[k], strict=True)
        }
        out.append((ns, "/palm_force", _json(ns, forces)))
        contact = {name: dict(zip("xyz", f, strict=True)) for name, f in zip(PALMS, palm_force_vec[k], strict=True)}
        out.append((ns, "/contact_force", _json(ns, {"frame_id": WORLD_FRAME, **contact})))
        wrenches = {name: {"force": dict(zip("xyz", w[:3], strict=True)),
                           "torque": dict(zip("xyz", w[3:], strict=True))}
                    for name, w in zip(WRISTS, wrist_wrench[k], strict=True)}
        out.append((ns, "/wrist_wrench", _json(ns, wrenches)))

        if k % TARGETS_EVERY:
            continue  # /tf and /targets at 50 Hz
        stamp = _stamp(ns)
        transforms = [
            FrameTransform(
                timestamp=stamp,
                parent_frame_id=WORLD_FRAME,
                child_frame_id=body,
                translation=Vector3(x=p[0], y=p[1], z=p[2]),
                rotation=Quaternion(x=q[1], y=q[2], z=q[3], w=q[0]),
            )
            for body, p, q in zip(log.body_names, body_pos[k], body_quat[k], strict=True)
        ]
        for (target_frame, measured_frame), target, measured in zip(ee_frames, ee_target[k], ee_pos[k], strict=True):
            for child, p in ((target_frame, target), (measured_frame, measured)):
                transforms.append(
                    FrameTransform(
                        timestamp=stamp,
                        parent_frame_id=WORLD_FRAME,
                        child_frame_id=child,
                        translation=Vector3(x=p[0], y=p[1], z=p[2]),
                        rotation=_IDENTITY,
                    )
                )
        transforms.append(FrameTransform(timestamp=stamp, parent_frame_id=camera.parent_frame_id,
                                         child_frame_id=camera.frame_id, translation=camera_translation,
                                         rotation=camera_rotation))
        out.append((ns, "/tf", FrameTransforms(transforms=transforms).SerializeToString()))

        spheres = [
            SpherePrimitive(
                pose=Pose(position=Vector3(x=p[0], y=p[1], z=p[2]), orientation=_IDENTITY),
                size=Vector3(x=TARGET_DIAMETER_M, y=TARGET_DIAMETER_M, z=TARGET_DIAMETER_M),
                color=_TARGET_COLOR,
            )
            for p in ee_target[k]
        ]
        entity = SceneEntity(timestamp=stamp, frame_id=WORLD_FRAME, id="ee_targets", spheres=spheres)
        out.append((ns, "/targets", SceneUpdate(entities=[entity]).SerializeToString()))

    for frame in camera_frames:
        ns = _to_ns(float(frame.t_s))
        message = _CAMERA_MESSAGES[frame.format](timestamp=_stamp(ns), frame_id=camera.frame_id, data=frame.data,
                                                 format=frame.format)
        out.append((ns, CAMERA_TOPIC, message.SerializeToString()))
    # Stable sort: time order keeps chunk time ranges disjoint; ties keep the per-step topic order.
    out.sort(key=lambda message: message[0])
    return out


def _register_channels(writer: Writer, camera: CameraFormat) -> dict[str, int]:
    """All channels up front, so a topic with no messages (no camera) still shows in the summary."""
    channels: dict[str, int] = {}
    for topic, (schema_name, schema) in _JSON_CHANNELS.items():
        schema_id = writer.register_schema(name=schema_name, encoding="jsonschema", data=json.dumps(schema).encode())
        channels[topic] = writer.register_channel(topic=topic, message_encoding="json", schema_id=schema_id)
    for topic, message_class in {CAMERA_TOPIC: _CAMERA_MESSAGES[camera], **_PROTO_CHANNELS}.items():
        schema_id = writer.register_schema(
            name=message_class.DESCRIPTOR.full_name,
            encoding="protobuf",
            data=build_file_descriptor_set(message_class).SerializeToString(),
        )
        channels[topic] = writer.register_channel(topic=topic, message_encoding="protobuf", schema_id=schema_id)
    return channels


def _atomic_write(path: Path, fill: Callable[[Writer], None], metadata: Mapping[str, Any]) -> Path:
    """Start an MCAP writer, let ``fill`` register channels and add messages, add the episode's typed metadata
    records, finish. Writes a temporary file in the same folder and ``os.replace``-s it, so readers never see a
    half-written episode and a failure leaves whatever was at ``path`` untouched."""
    values, types = mcap_metadata.encode({**metadata, "log_epoch_utc": LOG_EPOCH_UTC})
    path = Path(path)
    # Not tempfile.mkstemp: its 0600 mode would survive the rename; "xb" gets the usual umask-based mode.
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    try:
        with open(tmp, "xb") as stream:
            writer = Writer(stream, compression=_compression())
            writer.start()
            fill(writer)
            writer.add_metadata(mcap_metadata.VALUES_RECORD, values)
            writer.add_metadata(mcap_metadata.TYPES_RECORD, types)
            writer.finish()
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_episode_mcap(
    path: Path, log: ControlLog, camera: list[CameraFrame], metadata: Mapping[str, Any]
) -> Path:
    """Write ``log``, the chest camera's encoded frames (``camera_stream``: H.264 or JPEG, one format) and
    ``metadata`` (JSON values, kept typed: ``mcap_metadata``) to ``path``; returns ``path``. Bad input raises
    ValueError before any file exists."""
    _validate(log, camera)
    messages = _messages(log, camera)

    def fill(writer: Writer) -> None:
        channels = _register_channels(writer, _camera_format(camera))
        sequences = dict.fromkeys(channels, 0)
        for ns, topic, data in messages:
            writer.add_message(
                channel_id=channels[topic], log_time=ns, publish_time=ns, data=data, sequence=sequences[topic]
            )
            sequences[topic] += 1

    return _atomic_write(path, fill, metadata)


def shard_log_name(skill: str, episode: int) -> str:
    """The file name of an episode's MCAP log in a rollout shard's ``mcap/`` folder."""
    return f"{skill}_{episode:06d}.mcap"


def relabel_episode_mcap(source: Path, path: Path, metadata: Mapping[str, Any]) -> Path:
    """Copy the episode MCAP at ``source`` to ``path`` with ``metadata`` in place of its own: the release names
    each episode by its index in the release (``mcap_metadata.release_metadata``). Schemas, channels and messages
    are copied unchanged, in file order."""

    def fill(writer: Writer) -> None:
        with open(source, "rb") as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            schemas = {0: 0} | {key: writer.register_schema(name=s.name, encoding=s.encoding, data=s.data)
                                for key, s in sorted(summary.schemas.items())}
            channels = {key: writer.register_channel(topic=c.topic, message_encoding=c.message_encoding,
                                                     schema_id=schemas[c.schema_id], metadata=c.metadata)
                        for key, c in sorted(summary.channels.items())}
            for _, _, message in reader.iter_messages(log_time_order=False):
                writer.add_message(channel_id=channels[message.channel_id], log_time=message.log_time,
                                   publish_time=message.publish_time, data=message.data, sequence=message.sequence)

    return _atomic_write(path, fill, metadata)


def read_topics(path: Path) -> dict[str, int]:
    """Message count per topic (zero for registered but empty ones), from the summary's statistics."""
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    if summary is None or summary.statistics is None:
        raise ValueError(f"{path}: MCAP file has no summary statistics")
    counts = summary.statistics.channel_message_counts
    return {channel.topic: counts.get(channel_id, 0) for channel_id, channel in summary.channels.items()}
