"""Object storage: the local-directory and S3 backends, content-addressed artifacts and dataset releases.

`S3Store` is imported on first use (`storage.S3Store` or `from storage.s3 import S3Store`) so that local-only users
do not pay for importing boto3.
"""

from typing import TYPE_CHECKING, Any

from storage.artifacts import (
    ArtifactWriter,
    artifact_digest,
    artifact_prefix,
    fetch_artifact,
    find_artifact,
    list_artifacts,
    put_artifact,
    verify_artifact,
    write_artifact,
)
from storage.errors import (
    ArtifactCorruptError,
    ArtifactError,
    ArtifactExistsError,
    ArtifactNotFoundError,
    BucketNotFoundError,
    CredentialsError,
    EndpointUnreachableError,
    InvalidKeyError,
    ObjectNotFoundError,
    S3Error,
    StorageError,
)
from storage.keys import validate_key, validate_prefix
from storage.local import LocalStore
from storage.store import ObjectStore, open_store

if TYPE_CHECKING:
    from storage.s3 import S3Store

__all__ = [
    "ArtifactCorruptError",
    "ArtifactError",
    "ArtifactExistsError",
    "ArtifactNotFoundError",
    "ArtifactWriter",
    "BucketNotFoundError",
    "CredentialsError",
    "EndpointUnreachableError",
    "InvalidKeyError",
    "LocalStore",
    "ObjectNotFoundError",
    "ObjectStore",
    "S3Error",
    "S3Store",
    "StorageError",
    "artifact_digest",
    "artifact_prefix",
    "fetch_artifact",
    "find_artifact",
    "list_artifacts",
    "put_artifact",
    "open_store",
    "validate_key",
    "validate_prefix",
    "verify_artifact",
    "write_artifact",
]


def __getattr__(name: str) -> Any:
    if name == "S3Store":
        from storage.s3 import S3Store

        return S3Store
    raise AttributeError(f"module 'storage' has no attribute {name!r}")
