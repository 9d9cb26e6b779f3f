"""The ``opt2vla`` command line: one CLI, ``--help`` on every command; one module per command group."""

from __future__ import annotations

import importlib
import sys

import typer
import typer.core

from cli.common import app, debugging, print_error
from schemas.errors import ConfigError
from storage.errors import StorageError

__all__ = ["app", "main"]
COMMAND_GROUPS = ("stages", "scene", "datasets", "evaluate", "artifacts", "report", "bench")
"""Imported in this order, they register their commands in the order ``--help`` lists them."""
for _group in COMMAND_GROUPS:
    importlib.import_module(f"cli.{_group}")


PLACEHOLDERS = {"str": "TEXT", "int": "INTEGER", "float": "NUMBER", "path": "PATH", "int range": "INTEGER",
                "float range": "NUMBER"}


def _plain_placeholders(command: typer.core.TyperGroup | typer.core.TyperCommand) -> None:
    """Give every option and argument a placeholder in capitals (TEXT, INTEGER, PATH, [a|b]; none for a flag) where
    typer would show a Python type name (``<str>``, ``<list[str]>``, ``<bool>``). Set on the built command, by hand:
    typer has no setting for it (an argument's type column ignores its metavar, so its display is replaced)."""
    for param in command.params:
        if not isinstance(param, typer.core.TyperOption | typer.core.TyperArgument) or param.metavar is not None:
            continue
        label = param.display_type(None).strip("<>")
        many = label.startswith("list[")
        label = label.removeprefix("list[").removesuffix("]")
        flag = isinstance(param, typer.core.TyperOption) and param.is_flag
        label = "" if flag else PLACEHOLDERS.get(label, f"[{label}]" if "|" in label else label.upper())
        label += "..." if many and label else ""
        if isinstance(param, typer.core.TyperOption):
            param.metavar = label
        else:
            param.display_type_rich = lambda ctx, shown=label: shown
    original_help_option = command.get_help_option

    def help_option_as_flag(ctx: typer.Context):  # click builds ``--help`` on first use, typer then shows <bool>
        option = original_help_option(ctx)
        if option is not None:
            option.metavar = ""
        return option

    command.get_help_option = help_option_as_flag
    for sub in getattr(command, "commands", {}).values():
        _plain_placeholders(sub)


def main() -> None:
    """Run the CLI; any error (bad input, a store that refuses, a failed stage) ends in one line naming it and a
    non-zero exit: 2 for bad input and storage or file problems, 1 for anything else. ``--debug`` /
    ``OPT2VLA_DEBUG=1`` show the traceback instead."""
    try:
        command = typer.main.get_command(app)
        _plain_placeholders(command)
        command(prog_name="opt2vla")
    except Exception as exc:
        if debugging():
            raise
        expected = isinstance(exc, ConfigError | StorageError | OSError)
        message = " ".join(str(exc).split()) or repr(exc)
        shown = message if expected else f"{type(exc).__name__}: {message}"
        print_error(shown)
        sys.exit(2 if expected else 1)
