"""Readable messages for invalid configuration: the field, the value given and what is allowed."""

from __future__ import annotations

from typing import Any

from annotated_types import Ge, Gt, Le, Lt
from pydantic import BaseModel, ValidationError


def _allowed(model: type[BaseModel], field: str) -> str:
    info = model.model_fields.get(field)
    if info is None:
        return f"one of {sorted(model.model_fields)}"
    bounds = {type(m): m for m in info.metadata}
    lo = f"> {bounds[Gt].gt}" if Gt in bounds else f">= {bounds[Ge].ge}" if Ge in bounds else ""
    hi = f"< {bounds[Lt].lt}" if Lt in bounds else f"<= {bounds[Le].le}" if Le in bounds else ""
    parts = [p for p in (lo, hi) if p]
    return " and ".join(parts) if parts else (info.description or str(info.annotation))


def describe(error: ValidationError, model: type[BaseModel]) -> str:
    """One line per problem: ``field = value: what went wrong (allowed: ...)``."""
    lines = []
    for item in error.errors():
        field = ".".join(str(p) for p in item["loc"])
        value: Any = item.get("input")
        top = str(item["loc"][0]) if item["loc"] else ""
        lines.append(f"{field} = {value!r}: {item['msg']} (allowed: {_allowed(model, top)})")
    return "; ".join(lines)


class ConfigError(ValueError):
    """A configuration value is invalid; the message names the field, the value and what is allowed."""


def validated(model: type[BaseModel], values: dict[str, Any]) -> Any:
    """``model(**values)``, raising :class:`ConfigError` with a readable message."""
    try:
        return model(**values)
    except ValidationError as exc:
        raise ConfigError(f"invalid {model.__name__}: {describe(exc, model)}") from None
