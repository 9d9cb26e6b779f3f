"""`artifacts ...`: list, show, fetch, verify and put stored artifacts."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from cli.common import (
    DEFAULT_STORE,
    DigestArgument,
    EndpointOption,
    StageArgument,
    StoreOption,
    artifacts_app,
    console,
    open_checked_store,
    stdout,
)
from opt2vla.progress import summary_text
from storage.paths import check_writable


def _resolve(stage: str, digest: str, store: str, endpoint: str | None):
    """(store, manifest) of the one artifact of `stage` whose digest starts with `digest` (checked first)."""
    from storage.artifacts import check_digest_prefix, resolve_artifact

    check_digest_prefix(digest)
    opened = open_checked_store(store, endpoint)
    return opened, resolve_artifact(opened, stage, digest)


@artifacts_app.command("list")
def artifacts_list(
    stage: Annotated[str | None, typer.Option(help="only this stage")] = None,
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
    as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False,
) -> None:
    """Complete artifacts in the store (incomplete writes are never listed)."""
    from storage import list_artifacts

    manifests = list_artifacts(open_checked_store(store, s3_endpoint_url), stage)
    if as_json:
        print(json.dumps([{k: m[k] for k in ("stage", "digest", "created_at", "summary")} for m in manifests]))
        return
    table = Table(title=f"artifacts in {store}")
    for column in ("stage", "digest", "created", "files", "summary"):
        table.add_column(column)
    for m in manifests:
        table.add_row(m["stage"], m["digest"][:12], m["created_at"], str(len(m["files"])), summary_text(m["summary"]))
    stdout.print(table)


@artifacts_app.command("show")
def artifacts_show(
    stage: StageArgument,
    digest: DigestArgument,
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
) -> None:
    """Print an artifact's manifest (config, seed, code version, upstream digests, files, summary)."""
    print(json.dumps(_resolve(stage, digest, store, s3_endpoint_url)[1], indent=2))


@artifacts_app.command("fetch")
def artifacts_fetch(
    stage: StageArgument,
    digest: DigestArgument,
    to: Annotated[Path, typer.Option("--to", help="destination folder")],
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
) -> None:
    """Download an artifact's files and manifest into a folder, each file checked against its sha256 first."""
    from storage import fetch_artifact

    check_writable(to, folder=True, what="to the destination folder")
    opened, manifest = _resolve(stage, digest, store, s3_endpoint_url)
    fetch_artifact(opened, stage, manifest["digest"], to)
    console.print(f"{stage}/{manifest['digest'][:12]} in {to}: {len(manifest['files'])} files verified")


@artifacts_app.command("verify")
def artifacts_verify(
    stage: StageArgument,
    digest: DigestArgument,
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
) -> None:
    """Recompute every file's size and sha256 against the manifest; exit 1 naming each problem."""
    from storage import verify_artifact

    opened, manifest = _resolve(stage, digest, store, s3_endpoint_url)
    problems = verify_artifact(opened, stage, manifest["digest"])
    for problem in problems:
        console.print(f"corrupt: {problem}", style="red")
    if problems:
        raise typer.Exit(1)
    console.print(f"ok: {stage}/{manifest['digest'][:12]}, {len(manifest['files'])} files verified")


@artifacts_app.command("put")
def artifacts_put(
    folders: Annotated[list[Path], typer.Argument(help="artifact folders, as `artifacts fetch` writes them")],
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
) -> None:
    """Store fetched artifacts under their own digests (every file and the digest checked first), e.g. committed
    controllers into a fresh store: the stage that made one then finds it instead of training again."""
    from storage import put_artifact

    opened = open_checked_store(store, s3_endpoint_url)
    for folder in folders:
        manifest, stored = put_artifact(opened, folder)
        what = "stored" if stored else "already in the store"
        console.print(f"{manifest['stage']}/{manifest['digest'][:12]}: {what} ({len(manifest['files'])} files)")
