"""One static HTML page of what a store holds: the TO libraries, the controllers, every release's card and the VLA
planners, each with the digests and settings that made it; evaluation folders (``opt2vla eval ...``) add their
tables and figures. The page and its pictures go to one folder that opens without a server."""

from __future__ import annotations

import html
import json
import shutil
from collections.abc import Iterable
from pathlib import Path

from markdown_it import MarkdownIt

from storage import list_artifacts
from storage.artifacts import artifact_prefix
from storage.releases import list_releases
from storage.store import ObjectStore

STAGES: dict[str, tuple[str, str | None, tuple[str, ...]]] = {
    "to_generation": ("TO reference libraries", "summary.md", ("summary.png",)),
    "fct_training": ("Force-tracking controllers", None, ("training_curves.png",)),
    "release": ("Dataset releases", "README.md", ("card/force_by_band.png",)),
    "vla_training": ("VLA planners", None, ("curves.png",)),
}
"""Per stage: section title, the artifact's markdown (rendered), its pictures."""
EVALUATION_TABLES = ("force_tracking.md", "vla_offline.md", "closed_loop.md")
STYLE = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:.2em .5em;text-align:right}
th{background:#f3f3f3}img{max-width:100%;border:1px solid #ddd;margin:.3em 0}code{background:#f3f3f3}
section.artifact{border-top:1px solid #ddd;margin-top:1.5em}details pre{white-space:pre-wrap;font-size:.8em}"""


def write_report(store: ObjectStore, out: Path, results: Iterable[Path] = ()) -> Path:
    """Write ``out/index.html`` (and its pictures under ``out``) for ``store`` and the evaluation folders
    ``results``; returns the page's path."""
    out.mkdir(parents=True, exist_ok=True)
    markdown = MarkdownIt("commonmark", {"html": False}).enable("table")  # cards are untrusted: HTML escaped
    body = [f"<h1>opt2vla factory report</h1><p>Store: <code>{html.escape(store.url)}</code></p>"]
    releases = {r["digest"]: r for r in list_releases(store) if "problem" not in r}
    for stage, (title, page, pictures) in STAGES.items():
        manifests = list_artifacts(store, stage)
        body.append(f"<h2>{title} ({len(manifests)})</h2>")
        for manifest in manifests:
            body.append(_artifact_section(store, out, markdown, manifest, page, pictures, releases))
    for folder in results:
        body.append(_results_section(Path(folder), out, markdown))
    index = out / "index.html"
    index.write_text(f"<!doctype html><html><head><meta charset='utf-8'><title>opt2vla factory report</title>"
                     f"<style>{STYLE}</style></head><body>{''.join(body)}</body></html>")
    return index


def _artifact_section(store: ObjectStore, out: Path, markdown: MarkdownIt, manifest: dict, page: str | None,
                      pictures: tuple[str, ...], releases: dict[str, dict]) -> str:
    stage, digest = manifest["stage"], manifest["digest"]
    folder, key = Path(stage) / digest[:12], f"{artifact_prefix(stage, digest)}/"
    summary = manifest["summary"]
    name = " ".join(str(summary[k]) for k in ("skill", "variant") if k in summary)
    published = [f"{r['name']}@{r['version']}" for r in releases.values() if r["digest"] == digest]
    parts = [f"<section class='artifact'><h3>{html.escape(name or stage)} <code>{digest[:12]}</code>"
             f"{' — ' + ', '.join(published) if published else ''}</h3>",
             f"<p>code {html.escape(manifest['code_version'])}, seed {manifest['seed']}, created "
             f"{html.escape(manifest['created_at'])}; made from "
             f"{html.escape(', '.join(f'{s} {d[:12]}' for s, d in manifest['upstream'].items()) or 'nothing')}"
             f"</p>"]
    if page is not None and page in manifest["files"]:
        text = store.get_bytes(f"{key}{page}").decode()
        parts.append(_demoted(markdown.render(text)).replace('src="card/', f'src="{folder.as_posix()}/card/'))
    else:
        parts.append(_summary_table(summary))
    for picture in pictures:
        if picture in manifest["files"]:
            store.get_file(f"{key}{picture}", out / folder / picture)
            if not picture.startswith("card/"):  # the card's markdown shows its own pictures
                parts.append(f"<img src='{(folder / picture).as_posix()}' alt='{html.escape(picture)}'>")
    parts.append(f"<details><summary>settings</summary><pre>"
                 f"{html.escape(json.dumps(manifest['config'], indent=1))}</pre></details></section>")
    return "".join(parts)


def _demoted(page: str) -> str:
    """An artifact's own headings below the report's (h1-h3 -> h4-h6)."""
    for level in (3, 2, 1):
        page = page.replace(f"<h{level}>", f"<h{level + 3}>").replace(f"</h{level}>", f"</h{level + 3}>")
    return page


def _summary_table(summary: dict) -> str:
    rows = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(_shown(v))}</td></tr>"
                   for k, v in summary.items())
    return f"<table>{rows}</table>"


def _shown(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return json.dumps(value) if isinstance(value, dict | list) else str(value)


def _results_section(folder: Path, out: Path, markdown: MarkdownIt) -> str:
    """An evaluation folder's tables, figures and the command that made them (its provenance files)."""
    target = out / "results" / folder.name
    parts = [f"<h2>Evaluation: {html.escape(folder.name)}</h2>"]
    for name in ("provenance.json", "vla_provenance.json"):
        if (folder / name).is_file():
            provenance = json.loads((folder / name).read_text())
            parts.append(f"<p>command <code>{html.escape(str(provenance.get('command', '?')))}</code></p>")
    for name in EVALUATION_TABLES:
        if (folder / name).is_file():
            parts.append(_demoted(markdown.render((folder / name).read_text())))
    for picture in sorted(folder.glob("*.png")):
        target.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(picture, target / picture.name)
        parts.append(f"<img src='results/{html.escape(folder.name)}/{html.escape(picture.name)}' "
                     f"alt='{html.escape(picture.name)}'>")
    return "".join(parts)
