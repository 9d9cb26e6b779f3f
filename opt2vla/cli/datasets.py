"""`dataset ...`: list, inspect, pull, verify and compare releases."""

from __future__ import annotations

import json
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from opt2vla.cli.common import (
    DEFAULT_STORE,
    EndpointOption,
    ReleaseArgument,
    StoreOption,
    console,
    dataset_app,
    open_checked_store,
    print_result,
)
from storage.paths import check_writable


@dataset_app.command("list")
def dataset_list(store: StoreOption = DEFAULT_STORE, s3_endpoint_url: EndpointOption = None,
                 as_json: Annotated[bool, typer.Option("--json", help="print the version records as JSON")] = False
                 ) -> None:
    """Every published release in the store, oldest first."""
    from storage.releases import list_releases

    records = list_releases(open_checked_store(store, s3_endpoint_url))
    if as_json:
        print(json.dumps(records))
        return
    table = Table(title=f"releases in {store}")
    for column in ("release", "latest", "episodes", "frames", "size", "created", "digest"):
        table.add_column(column, overflow="fold")
    for r in records:
        summary = r["summary"]
        table.add_row(f"{r['name']}@{r['version']}", "yes" if r["latest"] else "", str(summary.get("episodes")),
                      str(summary.get("frames")), f"{summary.get('bytes', 0) / 1e6:.1f} MB", r["created"][:19],
                      r["digest"][:12])
    Console().print(table)


def _release_json(store, spec: str) -> tuple[dict, dict]:
    from storage.releases import release_manifest, resolve_release

    record = resolve_release(store, spec)
    return record, release_manifest(store, record)


@dataset_app.command("info")
def dataset_info(release: ReleaseArgument, store: StoreOption = DEFAULT_STORE,
                 s3_endpoint_url: EndpointOption = None,
                 as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False) -> None:
    """A release's summary, yield per skill and band (success-gated recording: released episodes / attempts),
    counts per skill and band, formats and sizes, and provenance."""
    from storage.artifacts import artifact_prefix
    from storage.releases import FORMATS, RELEASE_STAGE

    st = open_checked_store(store, s3_endpoint_url)
    record, manifest = _release_json(st, release)
    sizes = {fmt: sum(e["size"] for n, e in manifest["files"].items() if n.startswith(p))
             for fmt, (p,) in FORMATS.items()}
    episodes = _release_episodes(st, record)
    counts: dict[str, dict[str, int]] = {}
    for e in episodes:
        counts.setdefault(e["skill"], {}).setdefault(e["band"], 0)
        counts[e["skill"]][e["band"]] += 1
    quality = json.loads(st.get_bytes(f"{artifact_prefix(RELEASE_STAGE, record['digest'])}/meta/quality.json"))
    info = {"release": f"{record['name']}@{record['version']}", "digest": record["digest"],
            "created": record["created"], **quality, "summary": record["summary"], "counts": counts,
            "format_bytes": sizes, "files": len(manifest["files"]), "upstream": manifest["upstream"],
            "stage": RELEASE_STAGE}
    print_result(info, as_json, f"release {info['release']}")


def _release_episodes(store, record: dict) -> list[dict]:
    from storage.artifacts import artifact_prefix
    from storage.releases import RELEASE_STAGE

    raw = store.get_bytes(f"{artifact_prefix(RELEASE_STAGE, record['digest'])}/meta/episodes.jsonl")
    return [json.loads(line) for line in raw.decode().splitlines() if line]


class PullFormat(StrEnum):
    lerobot = "lerobot"
    gr00t = "gr00t"
    mcap = "mcap"
    all = "all"


@dataset_app.command("pull")
def dataset_pull(
    release: ReleaseArgument,
    to: Annotated[Path, typer.Option("--to", help="destination folder (new, empty, or this release's)")],
    format: Annotated[list[PullFormat] | None, typer.Option("--format", help="lerobot, gr00t, mcap or all")] = None,
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
) -> None:
    """Download a release (every file checked against its sha256; an interrupted pull resumes)."""
    from rich.progress import BarColumn, DownloadColumn, Progress, TextColumn

    from storage.releases import FORMATS, pull_release, release_manifest, resolve_release, selected_files

    chosen = [f.value for f in format or [PullFormat.all]]
    formats = list(FORMATS) if "all" in chosen else chosen
    check_writable(to, folder=True, what="to the destination folder")
    st = open_checked_store(store, s3_endpoint_url)
    record = resolve_release(st, release)
    total = sum(e["size"] for e in selected_files(release_manifest(st, record), formats).values())
    with Progress(TextColumn("{task.description}"), BarColumn(), DownloadColumn(), console=console) as progress:
        bar = progress.add_task(f"{record['name']}@{record['version']}", total=total)
        counts = pull_release(st, record, to, formats, on_file=lambda name, size: progress.advance(bar, size))
    console.print(f"{record['name']}@{record['version']} in {to}: {counts['downloaded']} files downloaded, "
                  f"{counts['kept']} already there; load with LeRobotDataset('opt2vla/{record['name']}', "
                  f"root='{to / 'lerobot'}')")


@dataset_app.command("verify")
def dataset_verify(folder: Annotated[Path, typer.Argument(help="a pulled release folder")]) -> None:
    """Check every file of a pulled release against its manifest, then that its formats agree episode by episode
    (meta/episodes.jsonl, LeRobot, GR00T and MCAP: prompt, target force, palm force, force reference, arm torque);
    exit 1 naming each problem."""
    from opt2vla.dataset.cross_check import cross_check_release
    from storage.releases import verify_release_dir

    problems = verify_release_dir(folder)
    if not problems:
        problems = cross_check_release(folder)
    for problem in problems:
        console.print(problem, style="red", markup=False)
    if problems:
        raise typer.Exit(1)
    console.print(f"{folder}: every file matches the manifest and the formats agree episode by episode",
                  markup=False)


@dataset_app.command("diff")
def dataset_diff(
    a: Annotated[str, typer.Argument(help="NAME@VERSION")],
    b: Annotated[str, typer.Argument(help="NAME@VERSION")],
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
    as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False,
) -> None:
    """What changed between two releases: counts per skill and band, config and upstream digests, frame schema."""
    from storage.artifacts import artifact_prefix
    from storage.releases import RELEASE_STAGE

    st = open_checked_store(store, s3_endpoint_url)
    sides = {}
    for spec in (a, b):
        record, manifest = _release_json(st, spec)
        info = json.loads(st.get_bytes(f"{artifact_prefix(RELEASE_STAGE, record['digest'])}/lerobot/meta/info.json"))
        counts: dict[str, int] = {}
        for e in _release_episodes(st, record):
            counts[f"{e['skill']}/{e['band']}"] = counts.get(f"{e['skill']}/{e['band']}", 0) + 1
        sides[spec] = {"counts": counts, "config": manifest["config"], "upstream": manifest["upstream"],
                       "features": info["features"]}

    def changed(key: str) -> dict:
        x, y = sides[a][key], sides[b][key]
        return {k: [x.get(k), y.get(k)] for k in sorted(set(x) | set(y)) if x.get(k) != y.get(k)}

    print_result({key: changed(key) for key in ("counts", "config", "upstream", "features")}, as_json,
                  f"{a} vs {b} (changed entries: [{a}, {b}])")
