"""Object keys: the one validation every store applies before any I/O.

A key is a relative, "/"-separated path. The rules keep a key inside a local root (no absolute paths, no "." or "..")
and mean the same object on every backend (no backslashes, no empty components, no control characters, at most
1024 UTF-8 bytes, which is S3's limit).
"""

from storage.errors import InvalidKeyError

MAX_KEY_BYTES = 1024

TEMP_MARKER = ".storage-tmp-"
"""Names starting with this are the stores' own temporary files and folders: refused in keys, skipped by `list`."""


def validate_key(key: str) -> str:
    """Return `key` unchanged if it is a valid object key, else raise `InvalidKeyError` saying why."""
    if not isinstance(key, str):
        raise InvalidKeyError(f"object key must be a string, got {type(key).__name__}")
    if not key:
        raise InvalidKeyError("object key is empty")
    bad = next((c for c in key if ord(c) < 0x20 or ord(c) == 0x7F), None)
    if bad is not None:
        raise InvalidKeyError(f"object key {key!r} contains the control character {bad!r}")
    if len(key.encode("utf-8")) > MAX_KEY_BYTES:
        raise InvalidKeyError(f"object key {key[:60]!r}... is longer than {MAX_KEY_BYTES} bytes")
    if "\\" in key:
        raise InvalidKeyError(f"object key {key!r} contains a backslash (use '/' to separate folders)")
    if key.startswith("/"):
        raise InvalidKeyError(f"object key {key!r} is absolute (keys are relative: drop the leading '/')")
    for part in key.split("/"):
        if part == "":
            raise InvalidKeyError(f"object key {key!r} has an empty path component")
        if part in (".", ".."):
            raise InvalidKeyError(f"object key {key!r} has a {part!r} path component")
        if part.startswith(TEMP_MARKER):
            raise InvalidKeyError(f"object key {key!r} uses the reserved temporary-name prefix {TEMP_MARKER!r}")
    return key


def validate_prefix(prefix: str) -> str:
    """Return `prefix` without a trailing "/" ("" means the whole store), or raise `InvalidKeyError`.

    A prefix names a folder: "a/b" (or "a/b/") covers "a/b/c" but not "a/bc".
    """
    if not isinstance(prefix, str):
        raise InvalidKeyError(f"prefix must be a string, got {type(prefix).__name__}")
    if prefix == "":
        return ""
    stripped = prefix[:-1] if prefix.endswith("/") else prefix
    if not stripped:
        raise InvalidKeyError(f"prefix {prefix!r} is absolute (use '' for the whole store)")
    try:
        return validate_key(stripped)
    except InvalidKeyError as exc:
        raise InvalidKeyError(str(exc).replace("object key", "prefix", 1)) from None


def join_key(*parts: str) -> str:
    """Join key parts with "/" and validate the result."""
    return validate_key("/".join(parts))
