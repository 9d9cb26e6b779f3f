"""`dataset ...`: list, inspect, pull, verify and compare releases."""

from __future__ import annotations

import json
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from cli.common import (
    DEFAULT_STORE,
    EndpointOption,
    ReleaseArgument,
    StoreOption,
    console,
    dataset_app,
    open_checked_store,
    print_result,
    stdout,
)
from storage.paths import check_writable


@dataset_app.command("list")
def dataset_list(store: StoreOption = DEFAULT_STORE, s3_endpoint_url: EndpointOption = None,
                 as_json: Annotated[bool, typer.Option("--json", help="print the version records as JSON")] = False
                 ) -> None:
    """Every published release in the store, oldest first. A version record that cannot be read is named (and the
    exit code is 1); the others are still listed."""
    from storage.releases import list_releases

    records = list_releases(open_checked_store(store, s3_endpoint_url))
    broken = [r for r in records if "problem" in r]
    if as_json:
        print(json.dumps(records))
    else:
        table = Table(title=f"releases in {store}")
        for column in ("release", "latest", "episodes", "frames", "size", "created", "digest"):
            table.add_column(column, overflow="fold")
        for r in records:
            if "problem" in r:
                continue
            summary = r["summary"]
            table.add_row(f"{r['name']}@{r['version']}", "yes" if r["latest"] else "", str(summary.get("episodes")),
                          str(summary.get("frames")), f"{summary.get('bytes', 0) / 1e6:.1f} MB",
                          str(r["created"])[:19], str(r["digest"])[:12])
        stdout.print(table)
    for r in broken:
        console.print(f"unreadable: {r['problem']}", style="red")
    if broken:
        raise typer.Exit(1)


def _release_json(store, spec: str) -> tuple[dict, dict]:
    from storage.releases import release_manifest, resolve_release

    record = resolve_release(store, spec)
    return record, release_manifest(store, record)


def _percent(value: float | None) -> str:
    return "-" if value is None else f"{value:.0%}"


def _newtons(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f} N"


def info_lines(record: dict, sizes: dict[str, int], quality: dict, store) -> list[str]:
    """`dataset info` for a person: what the release holds, what it cost, how to get it."""
    from storage.releases import download_and_load

    summary = record["summary"]
    lines = [f"{record['name']}@{record['version']}  (digest {record['digest'][:12]}, created "
             f"{str(record['created'])[:19]} UTC)",
             f"  {summary.get('episodes')} episodes, {summary.get('frames')} frames; "
             + ", ".join(f"{fmt} {size / 1e6:.1f} MB" for fmt, size in sizes.items()),
             "  skill          band     episodes / attempts   yield   falls   force MAE"]
    for skill, q in sorted(quality["skills"].items()):
        for band, b in [*q["bands"].items(), ("all", q)]:
            lines.append(f"  {skill:<14} {band:<8} {b['episodes']:>8} / {b['attempts']:<10} {_percent(b['yield']):>6}"
                         f"  {_percent(b['fall_rate']):>6}   {_newtons(b['force_mae_n'])}")
        if q.get("exhausted_slots"):
            lines.append(f"  {skill}: {q['exhausted_slots']} slot(s) ran out of attempts")
    download, load = download_and_load(record, store)
    return [*lines, f"  pull: {download} (--format lerobot for LeRobot alone)", f"  load: {load}"]


@dataset_app.command("info")
def dataset_info(release: ReleaseArgument, store: StoreOption = DEFAULT_STORE,
                 s3_endpoint_url: EndpointOption = None,
                 as_json: Annotated[bool, typer.Option("--json", help="print everything as JSON (for scripts)")]
                 = False) -> None:
    """A release in a few lines: episodes, frames, size per format, per skill and force band the released episodes
    and attempts (success-gated recording: yield = released / attempts), falls and force error, and how to pull
    and load it. --json adds the provenance. What it prints is checked against the release's manifest first."""
    from storage.records import parse_record
    from storage.releases import FORMATS, RELEASE_STAGE, read_release_file, release_episodes

    st = open_checked_store(store, s3_endpoint_url)
    record, manifest = _release_json(st, release)
    sizes = {fmt: sum(e["size"] for n, e in manifest["files"].items() if n.startswith(p))
             for fmt, (p,) in FORMATS.items()}
    counts: dict[str, dict[str, int]] = {}
    for e in release_episodes(st, record, manifest):
        counts.setdefault(e["skill"], {}).setdefault(e["band"], 0)
        counts[e["skill"]][e["band"]] += 1
    quality = parse_record(read_release_file(st, record, manifest, "meta/quality.json"),
                           f"meta/quality.json of {record['name']}@{record['version']}", ("skills",))
    if not as_json:
        for line in info_lines(record, sizes, quality, st):
            stdout.print(line)
        return
    print(json.dumps({"release": f"{record['name']}@{record['version']}", "digest": record["digest"],
                      "created": record["created"], **quality, "summary": record["summary"], "counts": counts,
                      "format_bytes": sizes, "files": len(manifest["files"]), "upstream": manifest["upstream"],
                      "stage": RELEASE_STAGE}))


class PullFormat(StrEnum):
    lerobot = "lerobot"
    gr00t = "gr00t"
    mcap = "mcap"
    all = "all"


@dataset_app.command("pull")
def dataset_pull(
    release: ReleaseArgument,
    to: Annotated[Path, typer.Option("--to", help="destination folder (new, empty, or this release's)")],
    format: Annotated[list[PullFormat] | None, typer.Option("--format", help=(
        "lerobot, gr00t, mcap or all (repeat for several); default: all. The local release is ~65 MB as lerobot "
        "alone, ~370 MB as all: `dataset info` gives each format's size"))] = None,
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
) -> None:
    """Download a release (every file checked against its sha256; an interrupted pull resumes)."""
    from rich.progress import BarColumn, DownloadColumn, Progress, TextColumn

    from storage.releases import (
        FORMATS,
        check_destination,
        pull_release,
        release_manifest,
        resolve_release,
        selected_files,
    )

    chosen = [f.value for f in format or [PullFormat.all]]
    formats = list(FORMATS) if "all" in chosen else chosen
    check_writable(to, folder=True, what="to the destination folder")
    st = open_checked_store(store, s3_endpoint_url)
    record = resolve_release(st, release)
    total = sum(e["size"] for e in selected_files(release_manifest(st, record), formats).values())
    check_destination(to, record)  # before the bar: a refusal is the one line the command prints
    with Progress(TextColumn("{task.description}"), BarColumn(), DownloadColumn(), console=console) as progress:
        bar = progress.add_task(f"{record['name']}@{record['version']}", total=total)
        counts = pull_release(st, record, to, formats, on_file=lambda name, size: progress.advance(bar, size))
    where = {"lerobot": f"LeRobotDataset('opt2vla/{record['name']}', root='{to / 'lerobot'}')",
             "gr00t": f"GR00T LeRobot v2.1 export in {to / 'gr00t'}",
             "mcap": f"MCAP logs for Foxglove in {to / 'mcap'}"}
    console.print(f"{record['name']}@{record['version']} in {to}: {counts['downloaded']} files downloaded, "
                  f"{counts['kept']} already there")
    for fmt in formats:
        stdout.print(where[fmt])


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
        console.print(problem, style="red")
    if problems:
        raise typer.Exit(1)
    console.print(f"{folder}: every file matches the manifest and the formats agree episode by episode")


@dataset_app.command("diff")
def dataset_diff(
    a: Annotated[str, typer.Argument(help="NAME@VERSION")],
    b: Annotated[str, typer.Argument(help="NAME@VERSION")],
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
    as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False,
) -> None:
    """What changed between two releases: counts per skill and band, config and upstream digests, frame schema."""
    from storage.records import parse_record
    from storage.releases import read_release_file, release_episodes

    st = open_checked_store(store, s3_endpoint_url)
    sides = {}
    for spec in (a, b):
        record, manifest = _release_json(st, spec)
        info = parse_record(read_release_file(st, record, manifest, "lerobot/meta/info.json"),
                            f"lerobot/meta/info.json of {spec}", ("features",))
        counts: dict[str, int] = {}
        for e in release_episodes(st, record, manifest):
            counts[f"{e['skill']}/{e['band']}"] = counts.get(f"{e['skill']}/{e['band']}", 0) + 1
        sides[spec] = {"counts": counts, "config": manifest["config"], "upstream": manifest["upstream"],
                       "features": info["features"]}

    def changed(key: str) -> dict:
        x, y = sides[a][key], sides[b][key]
        return {k: [x.get(k), y.get(k)] for k in sorted(set(x) | set(y)) if x.get(k) != y.get(k)}

    print_result({key: changed(key) for key in ("counts", "config", "upstream", "features")}, as_json,
                  f"{a} vs {b} (changed entries: [{a}, {b}])")
