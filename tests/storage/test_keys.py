"""Key validation: the rules that keep every key inside its store and meaning the same object on every backend."""

import pytest

from storage.errors import InvalidKeyError, StorageError
from storage.keys import MAX_KEY_BYTES, TEMP_MARKER, join_key, validate_key, validate_prefix

HOSTILE_KEYS = {
    "empty": "",
    "absolute": "/etc/passwd",
    "backslash": "a\\b",
    "windows traversal": "..\\..\\x",
    "dot": "./a",
    "inner dot": "a/./b",
    "dotdot": "..",
    "traversal": "a/../../b",
    "empty component": "a//b",
    "trailing slash": "a/",
    "nul": "a\x00b",
    "newline": "a\nb",
    "tab": "a\tb",
    "escape": "a\x1bb",
    "delete": "a\x7fb",
    "too long": "k" * (MAX_KEY_BYTES + 1),
    "too long in utf-8": "é" * (MAX_KEY_BYTES // 2 + 1),
    "reserved temp name": f"a/{TEMP_MARKER}1234",
}


@pytest.mark.parametrize("key", HOSTILE_KEYS.values(), ids=HOSTILE_KEYS.keys())
def test_hostile_keys_are_refused(key: str) -> None:
    with pytest.raises(InvalidKeyError):
        validate_key(key)


@pytest.mark.parametrize(
    "key", ["a", "a/b/c.parquet", "artifacts/to/abc/manifest.json", ".hidden", "a..b/c.", "é/ü", "k" * MAX_KEY_BYTES]
)
def test_ordinary_keys_pass_unchanged(key: str) -> None:
    assert validate_key(key) == key


def test_invalid_key_error_is_a_storage_error_and_a_value_error() -> None:
    with pytest.raises(StorageError) as info:
        validate_key("a/../b")
    assert isinstance(info.value, ValueError)
    assert "'..'" in str(info.value) and "a/../b" in str(info.value)


def test_non_string_keys_are_refused() -> None:
    with pytest.raises(InvalidKeyError):
        validate_key(b"a")  # type: ignore[arg-type]


def test_prefixes_are_folders_with_an_optional_trailing_slash() -> None:
    assert validate_prefix("") == ""
    assert validate_prefix("a/b/") == "a/b"
    assert validate_prefix("a/b") == "a/b"
    for bad in ("/", "/a", "a//", "../a", "a\\b"):
        with pytest.raises(InvalidKeyError, match="prefix"):
            validate_prefix(bad)


def test_join_key_validates_the_result() -> None:
    assert join_key("a", "b") == "a/b"
    with pytest.raises(InvalidKeyError):
        join_key("a", "..", "b")
