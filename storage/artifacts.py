"""Content-addressed artifacts (DESIGN §2): `artifacts/<stage>/<digest>/` holding files and a `manifest.json`.

The digest hashes the canonical JSON of stage, code version, config and upstream digests, so the same inputs give the
same key. An artifact exists only once its manifest does: on S3 the manifest is written last (the commit); on the
local backend the whole folder is staged under a hidden temporary name and renamed into place, so the file set
appears at once. A folder with files but no manifest (a killed writer) is invisible and is replaced by the next write.

Over 300 lines on purpose: the writer, the lookups and the verification share the manifest's rules (its keys, the
digest and file-name checks), which one module keeps in one place.
"""

import hashlib
import json
import os
import re
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from types import TracebackType
from typing import Any, cast

from storage.atomic import atomic_path, read_chunks, write_chunks
from storage.commit import MANIFEST, PendingArtifact, file_entry
from storage.errors import (
    ArtifactCorruptError,
    ArtifactError,
    ArtifactExistsError,
    ArtifactNotFoundError,
    InvalidKeyError,
    ObjectNotFoundError,
)
from storage.keys import validate_key
from storage.paths import inside
from storage.store import ObjectStore

ARTIFACTS = "artifacts"
_DIGEST = re.compile(r"^[0-9a-f]{64}$")
_DIGEST_PREFIX = re.compile(r"^[0-9a-f]{1,64}$")


def canonical_json(value: Any) -> str:
    """The one JSON text of `value` that digests are computed from (sorted keys, no spaces, ASCII only)."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=True)


def artifact_digest(stage: str, code_version: str, config: dict, upstream: dict[str, str]) -> str:
    """The sha256 (hex) of the canonical JSON of stage, code version, config and upstream digests."""
    _check_stage(stage)
    if not isinstance(code_version, str):
        raise ArtifactError(f"code_version of stage '{stage}' must be a string, got {type(code_version).__name__}")
    if not isinstance(config, dict):
        raise ArtifactError(f"config of stage '{stage}' must be a dict, got {type(config).__name__}")
    if not isinstance(upstream, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in upstream.items()
    ):
        raise ArtifactError(f"upstream of stage '{stage}' must map names to digest strings, got {upstream!r}")
    record = {"stage": stage, "code_version": code_version, "config": config, "upstream": upstream}
    try:
        text = canonical_json(record)
    except (TypeError, ValueError) as exc:
        raise ArtifactError(f"config of stage '{stage}' is not JSON data: {exc}") from None
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def artifact_prefix(stage: str, digest: str) -> str:
    """The folder key of an artifact: `artifacts/<stage>/<digest>`."""
    return f"{ARTIFACTS}/{_check_stage(stage)}/{_check_digest(digest)}"


def manifest_key(stage: str, digest: str) -> str:
    return f"{artifact_prefix(stage, digest)}/{MANIFEST}"


def validate_file_name(name: str) -> str:
    """An artifact file name: a valid key (sub-folders allowed), not the manifest's own name."""
    validate_key(name)
    if name == MANIFEST:
        raise InvalidKeyError(f"artifact file name '{MANIFEST}' is reserved for the manifest")
    return name


class ArtifactWriter:
    """Collects an artifact's files and summary inside a `with` block and commits them on a normal exit.

    Nothing is uploaded before the block ends; if it raises, nothing is committed.
    """

    def __init__(
        self,
        store: ObjectStore,
        *,
        stage: str,
        code_version: str,
        config: dict,
        seed: int | None,
        upstream: dict[str, str],
        digest: str | None = None,
    ) -> None:
        expected = artifact_digest(stage, code_version, config, upstream)
        if digest is not None and digest != expected:
            raise ArtifactError(
                f"digest {digest} of stage '{stage}' does not match its inputs (artifact_digest gives {expected})"
            )
        if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool)):
            raise ArtifactError(f"seed of stage '{stage}' must be an int or None, got {seed!r}")
        self.store = store
        self.stage = stage
        self.digest = expected
        self.code_version = code_version
        self.config = json.loads(canonical_json(config))  # a snapshot: later edits by the caller do not leak in
        self.seed = seed
        self.upstream = dict(upstream)
        self.summary: dict[str, Any] = {}
        self.manifest: dict[str, Any] | None = None
        self._items: dict[str, Path | bytes] = {}
        self._open = False

    @property
    def prefix(self) -> str:
        return artifact_prefix(self.stage, self.digest)

    def add_file(self, name: str, local_path: str | os.PathLike[str]) -> None:
        """Add the local file `local_path` as `name` (read when the block ends)."""
        path = Path(local_path)
        self._claim(name)
        if not path.is_file():
            raise FileNotFoundError(f"cannot add {path} to artifact {self.stage}/{self.digest}: no such local file")
        self._items[name] = path

    def add_bytes(self, name: str, data: bytes | bytearray | memoryview) -> None:
        """Add `data` as the file `name`."""
        self._claim(name)
        if not isinstance(data, bytes | bytearray | memoryview):
            raise TypeError(f"add_bytes needs bytes, got {type(data).__name__}")
        self._items[name] = bytes(data)

    def __enter__(self) -> "ArtifactWriter":
        if find_artifact(self.store, self.stage, self.digest) is not None:
            raise ArtifactExistsError(f"artifact {self.stage}/{self.digest} already exists in {self.store.url}")
        self._open = True
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._open = False
        if exc_type is None:
            self.manifest = self._commit()

    def _claim(self, name: str) -> None:
        if not self._open:
            raise ArtifactError("add files inside the `with write_artifact(...)` block")
        validate_file_name(name)
        for other in self._items:
            if other == name:
                raise ArtifactError(f"artifact file '{name}' was added twice")
            if other.startswith(f"{name}/") or name.startswith(f"{other}/"):
                raise ArtifactError(f"artifact files '{other}' and '{name}' would make one name a file and a folder")

    def _manifest(self, files: dict[str, dict[str, Any]]) -> tuple[dict[str, Any], bytes]:
        """The manifest and its JSON text (written last: its presence is what makes the artifact exist)."""
        manifest = {
            "stage": self.stage,
            "digest": self.digest,
            "code_version": self.code_version,
            "config": self.config,
            "seed": self.seed,
            "upstream": self.upstream,
            "files": files,
            "summary": self.summary,
            "created_at": datetime.now(UTC).isoformat(timespec="seconds"),
        }
        try:
            text = json.dumps(manifest, indent=2, sort_keys=True, ensure_ascii=True)
        except (TypeError, ValueError) as exc:
            raise ArtifactError(f"summary of artifact {self.stage}/{self.digest} is not JSON data: {exc}") from None
        return manifest, (text + "\n").encode("ascii")

    def _commit(self) -> dict[str, Any]:
        self._manifest({})  # fail on an unserializable summary before any upload
        return self.store.commit(PendingArtifact(f"{self.stage}/{self.digest}", self.prefix, dict(self._items),
                                                 self._manifest))


def write_artifact(
    store: ObjectStore,
    *,
    stage: str,
    code_version: str,
    config: dict,
    seed: int | None = None,
    upstream: dict[str, str] | None = None,
    digest: str | None = None,
) -> ArtifactWriter:
    """`with write_artifact(store, stage=..., ...) as w:` then `w.add_file` / `w.add_bytes` / `w.summary.update`.

    `digest`, when given, must equal `artifact_digest(stage, code_version, config, upstream)`: a manifest never
    claims inputs it was not addressed by. Writing an artifact that is already complete raises `ArtifactExistsError`.
    """
    return ArtifactWriter(
        store, stage=stage, code_version=code_version, config=config, seed=seed, upstream=upstream or {}, digest=digest
    )


def find_artifact(store: ObjectStore, stage: str, digest: str) -> dict[str, Any] | None:
    """The manifest of the complete artifact `stage`/`digest`, or None if there is none (or it is incomplete)."""
    key = manifest_key(stage, digest)
    try:
        raw = store.get_bytes(key)
    except ObjectNotFoundError:
        return None
    try:
        manifest = json.loads(raw)
    except ValueError:
        raise ArtifactCorruptError(f"manifest '{key}' in {store.url} is not valid JSON") from None
    problem = _manifest_problem(manifest, stage, digest)
    if problem:
        raise ArtifactCorruptError(f"manifest '{key}' in {store.url} {problem}")
    return manifest


def list_artifacts(store: ObjectStore, stage: str | None = None) -> list[dict[str, Any]]:
    """Manifests of the complete artifacts (of one stage, or all), sorted by stage then digest.

    Incomplete folders are skipped, and so are corrupt manifests (`verify_artifact` names what is wrong with them).
    """
    manifests = []
    for found_stage, digest in _with_manifest(store, stage):
        try:
            manifest = find_artifact(store, found_stage, digest)
        except (ArtifactCorruptError, InvalidKeyError):
            continue
        if manifest is not None:
            manifests.append(manifest)
    return manifests


def _with_manifest(store: ObjectStore, stage: str | None) -> Iterator[tuple[str, str]]:
    """(stage, digest) of every artifact folder (of one stage, or all) that holds a manifest, in key order."""
    folder = f"{ARTIFACTS}/{_check_stage(stage)}" if stage is not None else ARTIFACTS
    for key in store.list(folder):
        parts = key.split("/")
        if len(parts) == 4 and parts[3] == MANIFEST and _DIGEST.match(parts[2]):
            yield parts[1], parts[2]


def check_digest_prefix(prefix: str) -> str:
    """`prefix` if it can start a digest (1 to 64 lowercase hex characters), else `InvalidKeyError`."""
    if not isinstance(prefix, str) or not _DIGEST_PREFIX.match(prefix):
        raise InvalidKeyError(f"digest {prefix!r} is not a digest or a prefix of one (1 to 64 of 0-9a-f)")
    return prefix


def resolve_artifact(store: ObjectStore, stage: str, prefix: str) -> dict[str, Any]:
    """The manifest of the one complete artifact of `stage` whose digest starts with `prefix`. Unlike
    `list_artifacts`, a corrupt or hostile manifest is not skipped: it raises `ArtifactCorruptError` naming why."""
    check_digest_prefix(prefix)
    matches = [digest for _, digest in _with_manifest(store, stage) if digest.startswith(prefix)]
    if len(matches) != 1:
        found = "no" if not matches else f"{len(matches)}"
        raise ArtifactNotFoundError(f"{found} artifact of stage {stage!r} matches digest {prefix!r} in {store.url}")
    manifest = find_artifact(store, stage, matches[0])
    if manifest is None:  # removed since the listing
        raise ArtifactNotFoundError(f"artifact {stage}/{matches[0]} is not in {store.url} (no manifest)")
    return manifest


def verify_artifact(store: ObjectStore, stage: str, digest: str) -> list[str]:
    """Problems with a stored artifact, one readable line each (missing file, size or sha256 mismatch); [] = ok."""
    try:
        manifest = find_artifact(store, stage, digest)
    except ArtifactCorruptError as exc:
        return [str(exc)]
    if manifest is None:
        return [f"artifact {stage}/{digest} is not in {store.url} (no manifest: missing or incomplete)"]
    prefix = artifact_prefix(stage, digest)
    problems = []
    for name, entry in sorted(manifest["files"].items()):
        key = f"{prefix}/{name}"
        try:
            stored_size = store.size(key)
        except ObjectNotFoundError:
            problems.append(f"missing file '{name}' ({key})")
            continue
        if stored_size != entry["size"]:
            problems.append(f"size mismatch for '{name}': manifest {entry['size']} bytes, stored {stored_size} bytes")
            continue
        stored = file_entry(store.iter_bytes(key))
        if stored["sha256"] != entry["sha256"]:
            problems.append(f"sha256 mismatch for '{name}': manifest {entry['sha256']}, stored {stored['sha256']}")
    expected = {f"{prefix}/{name}" for name in manifest["files"]} | {f"{prefix}/{MANIFEST}"}
    for key in store.list(prefix):
        if key not in expected:
            problems.append(f"unexpected file '{key[len(prefix) + 1 :]}' (not in the manifest)")
    return problems


def fetch_artifact(store: ObjectStore, stage: str, digest: str, dest_dir: str | os.PathLike[str]) -> Path:
    """Download every file of the artifact (and its manifest) into `dest_dir`, each verified before it appears there.

    Raises `ArtifactNotFoundError` if there is no complete artifact, `ArtifactCorruptError` naming the first file that
    does not match its manifest.
    """
    manifest = find_artifact(store, stage, digest)
    if manifest is None:
        raise ArtifactNotFoundError(f"artifact {stage}/{digest} is not in {store.url} (no manifest)")
    dest = Path(dest_dir)
    prefix = artifact_prefix(stage, digest)
    paths = {name: inside(dest, name) for name in manifest["files"]}  # every name checked before the first write
    for name, entry in sorted(manifest["files"].items()):
        with atomic_path(paths[name]) as tmp:
            store.get_file(f"{prefix}/{name}", tmp)
            got = file_entry(read_chunks(tmp))
            if got != {"size": entry["size"], "sha256": entry["sha256"]}:
                raise ArtifactCorruptError(
                    f"file '{name}' of artifact {stage}/{digest} in {store.url} does not match its manifest: "
                    f"{got['size']} bytes sha256 {got['sha256']}, manifest {entry['size']} bytes sha256 "
                    f"{entry['sha256']}"
                )
    write_chunks(dest / MANIFEST, [json.dumps(manifest, indent=2, sort_keys=True).encode("ascii") + b"\n"])
    return dest


def put_artifact(store: ObjectStore, folder: str | os.PathLike[str]) -> tuple[dict[str, Any], bool]:
    """Store a fetched artifact (a folder as `fetch_artifact` writes it: the files and `manifest.json`) under its
    own digest, so that a committed controller seeds a fresh store and its stage finds it instead of recomputing it.

    The manifest must be addressed by its own inputs (its digest recomputed from stage, code version, config and
    upstream) and every file must match its size and sha256, all checked before anything is written; the folder may
    hold nothing else. An artifact already complete in the store is left as it is. Returns the stored manifest and
    whether this call stored it (``created_at`` is the time of the put)."""
    folder = Path(folder)
    try:
        manifest = json.loads((folder / MANIFEST).read_text(encoding="ascii"))
    except (OSError, ValueError) as exc:
        raise ArtifactCorruptError(f"{folder} holds no readable {MANIFEST}: {exc}") from None
    stage, digest = (manifest.get("stage"), manifest.get("digest")) if isinstance(manifest, dict) else (None, None)
    if not isinstance(stage, str) or not isinstance(digest, str):
        raise ArtifactCorruptError(f"{folder / MANIFEST} names no stage and digest")
    missing = [key for key in ("code_version", "config", "upstream", "summary") if key not in manifest]
    problem = (f"has no {', '.join(missing)}" if missing
               else _manifest_problem(manifest, _check_stage(stage), _check_digest(digest)))
    if problem:
        raise ArtifactCorruptError(f"{folder / MANIFEST} {problem}")
    existing = find_artifact(store, stage, digest)
    if existing is not None:
        return existing, False
    paths = {name: inside(folder, name) for name in manifest["files"]}
    for name, entry in sorted(manifest["files"].items()):
        got = file_entry(read_chunks(paths[name])) if paths[name].is_file() else None
        if got != {"size": entry["size"], "sha256": entry["sha256"]}:
            raise ArtifactCorruptError(f"file '{name}' in {folder} does not match its manifest "
                                       f"({entry['size']} bytes sha256 {entry['sha256']}): {got or 'missing'}")
    names = {path.relative_to(folder).as_posix() for path in folder.rglob("*") if path.is_file()}
    extra = sorted(names - set(manifest["files"]) - {MANIFEST})
    if extra:
        raise ArtifactCorruptError(f"{folder} holds files its manifest does not list: {', '.join(extra)}")
    with write_artifact(store, stage=stage, code_version=manifest["code_version"], config=manifest["config"],
                        seed=manifest.get("seed"), upstream=manifest["upstream"], digest=digest) as writer:
        for name, path in paths.items():
            writer.add_file(name, path)
        writer.summary.update(manifest["summary"])
    return cast(dict[str, Any], writer.manifest), True  # set when the block commits


def _check_stage(stage: str) -> str:
    if not isinstance(stage, str) or "/" in stage:
        raise InvalidKeyError(f"stage name {stage!r} must be one path component (no '/')")
    return validate_key(stage)


def _check_digest(digest: str) -> str:
    if not isinstance(digest, str) or not _DIGEST.match(digest):
        raise InvalidKeyError(f"artifact digest {digest!r} is not 64 lowercase hex characters (a sha256)")
    return digest


def _manifest_problem(manifest: Any, stage: str, digest: str) -> str | None:
    """Why a parsed manifest cannot be trusted, or None."""
    if not isinstance(manifest, dict):
        return "is not a JSON object"
    if manifest.get("stage") != stage or manifest.get("digest") != digest:
        return f"is for {manifest.get('stage')}/{manifest.get('digest')}, not {stage}/{digest}"
    return files_problem(manifest.get("files"))


def files_problem(files: Any) -> str | None:
    """Why the `files` table of a manifest (stored, or in a pulled folder) cannot be trusted, or None: every name
    must be a valid file name (relative, no "..", NUL or backslash: see `validate_key`) with a size and a sha256."""
    if not isinstance(files, dict):
        return "has no 'files' table"
    for name, entry in files.items():
        try:
            validate_file_name(name)
        except InvalidKeyError as exc:
            return f"lists a bad file name: {str(exc).replace('object key', 'file name', 1)}"
        size, sha = (entry.get("size"), entry.get("sha256")) if isinstance(entry, dict) else (None, None)
        if not isinstance(size, int) or not isinstance(sha, str):
            return f"has no size and sha256 for '{name}'"
    return None
