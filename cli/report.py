"""`report`: one static HTML page of a store's artifacts and evaluation folders."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from cli.common import DEFAULT_STORE, EndpointOption, StoreOption, app, console, open_checked_store
from schemas.errors import ConfigError
from storage.paths import check_writable


@app.command("report")
def report(
    out: Annotated[Path, typer.Option(help="folder for index.html and its pictures")] = Path("report"),
    results: Annotated[list[Path] | None, typer.Option(
        "--results", help="an evaluation folder (`opt2vla eval ... --out`) whose tables and figures to add; "
                          "repeatable")] = None,
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
) -> None:
    """Write OUT/index.html: an overview (the latest releases in numbers, a chest-camera frame per skill), then the
    TO libraries, controllers, release cards and VLA planners in the store, each labelled with its preset and with
    the code version, seed, settings and upstream digests that made it, then the evaluation folders' tables (flagged
    when they name artifacts the store lacks), then the licences."""
    from opt2vla.report import write_report

    for folder in results or []:
        if not folder.is_dir():
            raise ConfigError(f"--results {folder}: not a folder")
    check_writable(out, folder=True, what="the report")
    page = write_report(open_checked_store(store, s3_endpoint_url), out, results or [])
    console.print(f"report: {page.absolute().as_uri()}")
