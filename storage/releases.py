"""Dataset releases (DESIGN §2): a release is a content-addressed ``release`` artifact plus a version record.

``releases/<name>/versions/<version>.json`` names the artifact digest of an immutable version; publishing an existing
version is refused; ``releases/<name>/latest.json`` points at the newest. Pulling copies the artifact's files of the
chosen formats into a folder, each verified against the manifest before it appears there; files already present and
intact are kept, so an interrupted pull resumes. The folder keeps the manifest and a marker naming the release.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from storage.artifacts import artifact_prefix, files_problem, find_artifact
from storage.atomic import atomic_path, read_chunks, sweep_strays, write_chunks
from storage.commit import MANIFEST, file_entry
from storage.errors import ArtifactCorruptError, ArtifactNotFoundError, StorageError
from storage.keys import TEMP_MARKER
from storage.paths import inside
from storage.records import CorruptRecordError, parse_lines, parse_record
from storage.store import ObjectStore

RELEASES = "releases"
RELEASE_STAGE = "release"
MARKER = ".opt2vla-release.json"
FORMATS: dict[str, tuple[str, ...]] = {"lerobot": ("lerobot/",), "gr00t": ("gr00t/",), "mcap": ("mcap/",)}
"""Top-level folders of each pull format; every pull also takes the card, metadata and provenance files."""
SHARED_PREFIXES = ("README.md", "card/", "meta/", "provenance/")
_NAME = re.compile(r"^[a-z0-9][a-z0-9_.-]{0,63}$")
_NUMBERED = re.compile(r"v([0-9]+)")
RECORD_KEYS = ("name", "version", "digest", "created", "summary")
"""What every version record holds (`publish_release` writes them)."""


class ReleaseError(StorageError):
    """A release that does not exist, already exists, or a pull that would clobber other data."""


def check_name(kind: str, value: str) -> str:
    """`value` if it is a valid dataset name or version (`kind` names which, for the message), else `ReleaseError`."""
    if not isinstance(value, str) or not _NAME.fullmatch(value):
        raise ReleaseError(f"invalid {kind} {value!r}: lowercase letters, digits, '.', '_' or '-', at most 64")
    return value


def check_publish_version(version: str) -> str:
    """`version` if a release may be published under it: a valid name, not ``latest`` (which ``NAME`` alone
    means), and, when it starts with ``v`` and a non-letter, ``v<N>`` with N >= 1 (``v0``, ``v-1``, ``v01`` are
    refused: they would sort beside the numbered versions `next_version` makes)."""
    check_name("version", version)
    if version == "latest" or (version[:1] == "v" and not version[1:2].isalpha()
                               and not re.fullmatch(r"v[1-9][0-9]*", version)):
        raise ReleaseError(f"version {version!r} cannot be published: use v<N> with N >= 1 (or leave it out for the "
                           "next one), or a name other than 'latest'")
    return version


def _version_key(name: str, version: str) -> str:
    return f"{RELEASES}/{check_name('dataset name', name)}/versions/{check_name('version', version)}.json"


def _latest_key(name: str) -> str:
    return f"{RELEASES}/{check_name('dataset name', name)}/latest.json"


def publish_release(store: ObjectStore, name: str, version: str, digest: str, summary: dict[str, Any]) -> dict:
    """Record ``name@version`` -> the release artifact ``digest`` and move ``latest`` to it."""
    key = _version_key(name, check_publish_version(version))
    if store.exists(key):
        raise ReleaseError(f"release {name}@{version} already exists in {store.url}; releases are immutable: "
                           "publish a new version")
    if find_artifact(store, RELEASE_STAGE, digest) is None:
        raise ArtifactNotFoundError(f"release artifact {digest} is not in {store.url}")
    record = {"name": name, "version": version, "digest": digest, "created": datetime.now(UTC).isoformat(),
              "summary": summary}
    store.put_bytes(key, json.dumps(record, indent=1).encode())
    store.put_bytes(_latest_key(name), json.dumps({"version": version}).encode())
    return record


def download_and_load(record: dict, store: ObjectStore) -> tuple[str, str]:
    """The command that downloads a published release (from an S3 store, with its endpoint) and the line that loads
    it in LeRobot (``DIR``: the folder it is pulled into), as the CLI and the Prefect UI show them."""
    endpoint = getattr(store, "endpoint_url", None)
    where = f"--store {store.url}" + (f" --s3-endpoint-url {endpoint}" if endpoint else "")
    return (f"opt2vla dataset pull {record['name']}@{record['version']} {where} --to DIR",
            f"LeRobotDataset('opt2vla/{record['name']}', root='DIR/lerobot')")


def _read_record(store: ObjectStore, key: str) -> dict:
    record = parse_record(store.get_bytes(key), f"'{key}' in {store.url}", RECORD_KEYS)
    if not isinstance(record["digest"], str) or not isinstance(record["summary"], dict):
        raise CorruptRecordError(f"'{key}' in {store.url} has no digest string and summary object")
    return record


def list_releases(store: ObjectStore, name: str | None = None) -> list[dict]:
    """Every version record (of one dataset, or all), oldest first, with ``latest`` marked. A record that cannot
    be read does not hide the others: it is listed with its name and version (from its key) and ``problem``, the
    one line saying what is wrong with it, and no digest."""
    records = []
    for key in store.list(f"{RELEASES}/{check_name('dataset name', name)}" if name else RELEASES):
        parts = key.split("/")
        if len(parts) == 4 and parts[2] == "versions" and parts[3].endswith(".json"):
            try:
                records.append(_read_record(store, key))
            except CorruptRecordError as exc:
                records.append({"name": parts[1], "version": parts[3].removesuffix(".json"), "created": "",
                                "problem": str(exc)})
    latest = {}
    for dataset in {r["name"] for r in records}:
        try:
            latest[dataset] = latest_version(store, dataset)
        except CorruptRecordError as exc:
            latest[dataset] = None
            records.append({"name": dataset, "version": "latest", "created": "", "problem": str(exc)})
    for r in records:
        r["latest"] = latest[r["name"]] == r["version"]
    return sorted(records, key=lambda r: (r["name"], str(r["created"])))


def next_version(store: ObjectStore, name: str) -> str:
    """``v<N+1>`` for the highest ``v<N>`` published of ``name`` (``v1`` for none): versions a store is missing, or
    ones named otherwise, never make the next number repeat or fall behind the newest."""
    numbers = [int(match[1]) for r in list_releases(store, name) if (match := _NUMBERED.fullmatch(r["version"]))]
    return f"v{max(numbers, default=0) + 1}"


def latest_version(store: ObjectStore, name: str) -> str | None:
    key = _latest_key(name)
    if not store.exists(key):
        return None
    version = parse_record(store.get_bytes(key), f"'{key}' in {store.url}", ("version",))["version"]
    if not isinstance(version, str) or not _NAME.fullmatch(version):
        raise CorruptRecordError(f"'{key}' in {store.url} names no valid version ({version!r})")
    return version


def resolve_release(store: ObjectStore, spec: str) -> dict:
    """The version record of ``NAME`` (latest) or ``NAME@VERSION``."""
    name, at, version = spec.partition("@")
    if at and not version:
        raise ReleaseError(f"{spec!r} names no version: write NAME for the latest or NAME@VERSION")
    version = version or latest_version(store, name) or ""
    if not version or not store.exists(_version_key(name, version)):
        known = [r["version"] for r in list_releases(store, name)] if _NAME.fullmatch(name) else []
        raise ReleaseError(f"no release {spec!r} in {store.url}" + (
            f" (versions: {', '.join(known)})" if known else " (no versions of that dataset)"))
    return _read_record(store, _version_key(name, version))


def read_release_file(store: ObjectStore, record: dict, manifest: dict, name: str) -> bytes:
    """The release file ``name`` (e.g. ``meta/quality.json``), checked against its manifest entry."""
    entry = manifest["files"].get(name)
    if entry is None:
        raise ArtifactCorruptError(f"release {record['name']}@{record['version']} has no file '{name}'")
    raw = store.get_bytes(f"{artifact_prefix(RELEASE_STAGE, record['digest'])}/{name}")
    if file_entry([raw]) != _sized(entry):
        raise ArtifactCorruptError(f"file '{name}' of release {record['name']}@{record['version']} in {store.url} "
                                   "does not match its manifest")
    return raw


def release_episodes(store: ObjectStore, record: dict, manifest: dict) -> list[dict]:
    """The release's ``meta/episodes.jsonl`` rows, verified against the manifest."""
    return parse_lines(read_release_file(store, record, manifest, "meta/episodes.jsonl"),
                       f"meta/episodes.jsonl of {record['name']}@{record['version']}", ("skill", "band"))


def release_manifest(store: ObjectStore, record: dict) -> dict:
    manifest = find_artifact(store, RELEASE_STAGE, record["digest"])
    if manifest is None:
        raise ArtifactNotFoundError(f"release {record['name']}@{record['version']}: artifact {record['digest']} is "
                                    f"missing from {store.url}")
    return manifest


def selected_files(manifest: dict, formats: list[str]) -> dict[str, dict]:
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise ReleaseError(f"unknown format {unknown[0]!r} (allowed: {', '.join(FORMATS)}, all)")
    prefixes = SHARED_PREFIXES + tuple(p for f in formats for p in FORMATS[f])
    return {name: entry for name, entry in manifest["files"].items() if name.startswith(prefixes)}


def pull_release(store: ObjectStore, record: dict, dest: Path, formats: list[str],
                 on_file: Callable[[str, int], None] | None = None) -> dict[str, int]:
    """Download the release's files of ``formats`` into ``dest``; ``on_file(name, size)`` after each file. Returns
    counts of downloaded and kept (already intact) files."""
    manifest = release_manifest(store, record)
    files = selected_files(manifest, formats)
    marker = check_destination(dest, record)
    paths = {name: inside(dest, name) for name in files}  # every name checked before the first write
    dest.mkdir(parents=True, exist_ok=True)
    for folder in {dest, *(path.parent for path in paths.values())}:
        sweep_strays(folder)  # what an interrupted pull left
    write_chunks(dest / MARKER, [json.dumps(marker | {"formats": sorted(formats)}).encode()])
    prefix = artifact_prefix(RELEASE_STAGE, record["digest"])
    counts = {"downloaded": 0, "kept": 0}
    for name, entry in sorted(files.items()):
        path = paths[name]
        if path.is_file() and path.stat().st_size == entry["size"] and file_entry(read_chunks(path)) == _sized(entry):
            counts["kept"] += 1
        else:
            _download(store, prefix, name, entry, path, record)
            counts["downloaded"] += 1
        if on_file:
            on_file(name, entry["size"])
    write_chunks(dest / MANIFEST, [json.dumps(manifest | {"files": files}, indent=1, sort_keys=True).encode()])
    return counts


def _download(store: ObjectStore, prefix: str, name: str, entry: dict, path: Path, record: dict) -> None:
    """One file, verified before it is renamed into place."""
    with atomic_path(path) as tmp:
        store.get_file(f"{prefix}/{name}", tmp)
        if file_entry(read_chunks(tmp)) != _sized(entry):
            raise ArtifactCorruptError(f"file '{name}' of release {record['name']}@{record['version']} in "
                                       f"{store.url} does not match its manifest")


def _sized(entry: dict) -> dict:
    return {"size": entry["size"], "sha256": entry["sha256"]}


def check_destination(dest: Path, record: dict) -> dict:
    """Refuse a pull of ``record`` into ``dest`` that would mix datasets; returns the marker the pull writes."""
    marker = {"name": record["name"], "version": record["version"], "digest": record["digest"]}
    if not dest.exists() or not any(dest.iterdir()):
        return marker
    if not (dest / MARKER).is_file():
        raise ReleaseError(f"{dest} is not empty and holds no release: pull into an empty or new folder")
    held = parse_record((dest / MARKER).read_bytes(), str(dest / MARKER), ("digest",))
    if held.get("digest") != marker["digest"]:
        raise ReleaseError(f"{dest} holds {held.get('name')}@{held.get('version')}, not {marker['name']}@"
                           f"{marker['version']}: refusing to overwrite a different dataset")
    return marker


def verify_release_dir(dest: Path) -> list[str]:
    """Problems with a pulled release folder, one line each (missing, size or sha256 mismatch); [] = intact."""
    if not (dest / MANIFEST).is_file() or not (dest / MARKER).is_file():
        return [f"{dest} is not a pulled release (no {MANIFEST} or {MARKER})"]
    try:
        files = json.loads((dest / MANIFEST).read_text()).get("files")
    except (ValueError, AttributeError):
        files = None
    problem = files_problem(files)
    if problem:
        raise ArtifactCorruptError(f"{dest / MANIFEST} {problem}")
    paths = {name: inside(dest, name) for name in files}  # every name checked before the first file is read
    problems = [f"stray partial file '{path.relative_to(dest).as_posix()}' (an interrupted pull; the next pull of "
                "this release removes it)" for path in sorted(dest.rglob(f"{TEMP_MARKER}*"))]
    for name, entry in sorted(files.items()):
        path = paths[name]
        if not path.is_file():
            problems.append(f"missing file '{name}'")
        elif path.stat().st_size != entry["size"]:
            problems.append(f"size mismatch for '{name}': manifest {entry['size']} bytes, found {path.stat().st_size}")
        elif file_entry(read_chunks(path))["sha256"] != entry["sha256"]:
            problems.append(f"sha256 mismatch for '{name}' (corrupted or modified)")
    return problems
