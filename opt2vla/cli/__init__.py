"""The ``opt2vla`` command line: one CLI, ``--help`` on every command; one module per command group."""

from __future__ import annotations

import importlib
import sys

from opt2vla.cli.common import app, debugging, print_error
from schemas.errors import ConfigError
from storage.errors import StorageError

__all__ = ["app", "main"]
COMMAND_GROUPS = ("stages", "scene", "datasets", "evaluate", "artifacts", "report", "bench")
"""Imported in this order, they register their commands in the order ``--help`` lists them."""
for _group in COMMAND_GROUPS:
    importlib.import_module(f"opt2vla.cli.{_group}")


def main() -> None:
    """Run the CLI; any error (bad input, a store that refuses, a failed stage) ends in one line naming it and a
    non-zero exit: 2 for bad input and storage or file problems, 1 for anything else. ``--debug`` /
    ``OPT2VLA_DEBUG=1`` show the traceback instead."""
    try:
        app()
    except Exception as exc:
        if debugging():
            raise
        expected = isinstance(exc, ConfigError | StorageError | OSError)
        message = " ".join(str(exc).split()) or repr(exc)
        shown = message if expected else f"{type(exc).__name__}: {message}"
        print_error(shown)
        sys.exit(2 if expected else 1)
