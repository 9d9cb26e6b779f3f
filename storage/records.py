"""Reading the small JSON records of a store or a pulled folder (version records, ``latest.json``, a pull marker,
``meta/quality.json``, ``meta/episodes.jsonl``) so that a corrupt one fails in one line naming it.

A record written by this project is always a JSON object with known keys; anything else (truncated bytes, a list, a
missing key) means the file was damaged or written by something else, and the error says which file and how.
"""

from __future__ import annotations

import json
from typing import Any

from storage.errors import StorageError


class CorruptRecordError(StorageError):
    """A record that is not valid JSON, not a JSON object, or lacks a key every such record has."""


def parse_record(raw: bytes | str, where: str, required: tuple[str, ...] = ()) -> dict[str, Any]:
    """The JSON object in ``raw`` (read from ``where``, named in the error) holding every key in ``required``."""
    try:
        value = json.loads(raw)
    except (ValueError, UnicodeDecodeError):
        raise CorruptRecordError(f"{where} is not valid JSON") from None
    if not isinstance(value, dict):
        raise CorruptRecordError(f"{where} is not a JSON object (found {type(value).__name__})")
    missing = [key for key in required if key not in value]
    if missing:
        raise CorruptRecordError(f"{where} lacks {', '.join(missing)}")
    return value


def parse_lines(raw: bytes | str, where: str, required: tuple[str, ...] = ()) -> list[dict[str, Any]]:
    """Every non-empty line of a JSON-lines file as `parse_record` reads it; the error names the line."""
    text = raw.decode(errors="replace") if isinstance(raw, bytes) else raw
    return [parse_record(line, f"{where} line {number}", required)
            for number, line in enumerate(text.splitlines(), start=1) if line.strip()]
