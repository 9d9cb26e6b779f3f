"""The storage errors: every one is a `ValueError` with a one-line message that names what went wrong.

Messages never contain credentials: S3 errors name the endpoint and the bucket, never the keys.
"""


class StorageError(ValueError):
    """Base of every error raised by `storage`."""


class InvalidKeyError(StorageError):
    """A key, prefix or artifact file name that could escape the store or that a backend cannot hold."""


class ObjectNotFoundError(StorageError):
    """No object at the key (or the key names a folder, not an object)."""


class S3Error(StorageError):
    """An S3 request failed for a reason that has no more specific class."""


class BucketNotFoundError(S3Error):
    """The bucket does not exist at the endpoint."""


class CredentialsError(S3Error):
    """No credentials were found, or the endpoint refused them."""


class EndpointUnreachableError(S3Error):
    """The S3 endpoint did not answer (connection refused, DNS failure, timeout)."""


class NotAnS3EndpointError(S3Error):
    """The endpoint answers HTTP, but not as an S3 server does (no ``x-amz-*`` header, no XML error)."""


class ArtifactError(StorageError):
    """An artifact that cannot be written, found or trusted."""


class ArtifactExistsError(ArtifactError):
    """A complete artifact with that stage and digest is already in the store (artifacts are immutable)."""


class ArtifactNotFoundError(ArtifactError, ObjectNotFoundError):
    """No complete artifact (manifest present) with that stage and digest."""


class ArtifactCorruptError(ArtifactError):
    """A stored artifact file does not match its manifest."""
