"""One static HTML page of what a store holds: an overview (the latest releases in numbers, chest-camera frames of
their episodes, contents), then the TO libraries, the controllers, every release's card and the VLA planners, each
labelled with the preset whose settings made it and with the digests and settings behind it; evaluation folders
(``opt2vla eval ...``) add their tables and figures, with a warning where they describe artifacts this store does
not hold. The licences the cards carry close the page. The page and its pictures go to one folder that opens
without a server."""

from __future__ import annotations

import html
import json
import re
import shutil
import tempfile
from collections.abc import Iterable
from pathlib import Path

from markdown_it import MarkdownIt

from opt2vla.progress import summary_items
from opt2vla.provenance import stage_version
from schemas.dataset import CAMERA_KEY
from schemas.presets import PRESETS, Preset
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
LICENCE_HEADING = "\n## Licence"
GR00T_VIDEO = "gr00t/videos/chunk-{chunk:03d}/" + CAMERA_KEY + "/episode_{episode:06d}.mp4"
"""One episode's chest camera in the release's GR00T export (1 000 episodes a chunk)."""
DIGEST = re.compile(r"\b[0-9a-f]{64}\b")
STYLE = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:.2em .5em;text-align:right}
th{background:#f3f3f3}img{max-width:100%;border:1px solid #ddd;margin:.3em 0}code{background:#f3f3f3}
section.artifact{border-top:1px solid #ddd;margin-top:1.5em}details pre{white-space:pre-wrap;font-size:.8em}
nav a{margin-right:1em}figure{display:inline-block;margin:0 1em 1em 0;max-width:330px}figcaption{font-size:.85em}
.warning{background:#fff4e0;border-left:4px solid #e69500;padding:.5em 1em}.preset{color:#666;font-weight:normal}"""


def write_report(store: ObjectStore, out: Path, results: Iterable[Path] = ()) -> Path:
    """Write ``out/index.html`` (and its pictures under ``out``) for ``store`` and the evaluation folders
    ``results``; returns the page's path."""
    out.mkdir(parents=True, exist_ok=True)
    markdown = MarkdownIt("commonmark", {"html": False}).enable("table")  # cards are untrusted: HTML escaped
    releases = [r for r in list_releases(store) if "problem" not in r]
    by_digest = {r["digest"]: r for r in releases}
    manifests = {stage: list_artifacts(store, stage) for stage in STAGES}
    held = {m["digest"] for m in list_artifacts(store)} | set(by_digest)
    licences: dict[str, None] = {}
    sections = []
    for stage, (title, page, pictures) in STAGES.items():
        sections.append(f"<h2 id='{stage}'>{title} ({len(manifests[stage])})</h2>")
        for manifest in manifests[stage]:
            sections.append(_artifact_section(store, out, markdown, manifest, page, pictures, by_digest, licences))
    folders = [Path(folder) for folder in results]
    sections += [_results_section(folder, out, markdown, held) for folder in folders]
    if licences:
        sections.append("<h2 id='licences'>Licences</h2>" + "".join(_demoted(markdown.render(text))
                                                                    for text in licences))
    contents = [("overview", "Overview"), *((s, f"{t} ({len(manifests[s])})") for s, (t, _, _) in STAGES.items()),
                *((_anchor(f), f"Evaluation: {f.name}") for f in folders),
                *([("licences", "Licences")] if licences else [])]
    nav = "<nav>" + "".join(f"<a href='#{a}'>{html.escape(t)}</a>" for a, t in contents) + "</nav>"
    body = (f"<h1>opt2vla factory report</h1><p>Store: <code>{html.escape(store.url)}</code></p>{nav}"
            f"{_overview(store, out, releases, manifests)}{''.join(sections)}")
    index = out / "index.html"
    index.write_text(f"<!doctype html><html><head><meta charset='utf-8'><title>opt2vla factory report</title>"
                     f"<style>{STYLE}</style></head><body>{body}</body></html>")
    return index


def _overview(store: ObjectStore, out: Path, releases: list[dict], manifests: dict[str, list[dict]]) -> str:
    """The latest version of each dataset in numbers, and one chest-camera frame per skill of each."""
    latest = [r for r in releases if r["latest"]]
    rows = "".join(
        f"<tr><th>{html.escape(r['name'])}@{html.escape(r['version'])}</th><td>{s.get('episodes')}</td>"
        f"<td>{s.get('frames')}</td><td>{s.get('bytes', 0) / 1e6:.0f} MB</td><td>{s.get('success_rate', 0):.0%}</td>"
        f"<td>{s.get('fall_rate', 0):.0%}</td><td>{html.escape(_yields(s))}</td>"
        f"<td>{sum(x['name'] == r['name'] for x in releases)}</td></tr>"
        for r in latest for s in [r["summary"]])
    table = ("<table><tr><th>latest release</th><th>episodes</th><th>frames</th><th>size</th><th>task success</th>"
             f"<th>falls</th><th>yield</th><th>versions</th></tr>{rows}</table>" if latest
             else "<p>No release in this store yet.</p>")
    counts = ", ".join(f"{len(manifests[s])} {t.lower()}" for s, (t, _, _) in STAGES.items())
    release_manifests = {m["digest"]: m for m in manifests["release"]}
    frames = "".join(_thumbnails(store, out, release_manifests[r["digest"]], f"{r['name']}@{r['version']}")
                     for r in latest if r["digest"] in release_manifests)
    return f"<h2 id='overview'>Overview</h2>{table}<p>The store holds {counts}.</p>{frames}"


def _yields(summary: dict) -> str:
    return ", ".join(f"{skill} {y:.0%}" for skill, y in sorted(summary.get("yield", {}).items()))


def _thumbnails(store: ObjectStore, out: Path, manifest: dict, spec: str) -> str:
    """The middle frame of the first episode of each skill (from the GR00T export's per-episode videos)."""
    from PIL import Image

    key = f"{artifact_prefix(manifest['stage'], manifest['digest'])}/"
    if "meta/episodes.jsonl" not in manifest["files"]:
        return ""
    episodes = [json.loads(line) for line in store.get_bytes(f"{key}meta/episodes.jsonl").decode().splitlines()
                if line.strip()]
    first: dict[str, tuple[int, dict]] = {}
    for index, episode in enumerate(episodes):
        first.setdefault(str(episode.get("skill")), (index, episode))
    figures = []
    for skill, (index, episode) in sorted(first.items()):
        video = GR00T_VIDEO.format(chunk=index // 1000, episode=index)
        if video not in manifest["files"]:
            continue
        picture = Path("release") / manifest["digest"][:12] / f"frame_{skill}.jpg"
        with tempfile.TemporaryDirectory() as tmp:
            store.get_file(f"{key}{video}", Path(tmp) / "episode.mp4")
            middle = _middle_frame(Path(tmp) / "episode.mp4")
        (out / picture).parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(middle).save(out / picture, quality=85)
        caption = f"{skill}, {episode.get('band', '?')}: “{episode.get('prompt', '')}”"
        figures.append(f"<figure><img src='{picture.as_posix()}' alt='{html.escape(skill)} chest camera'>"
                       f"<figcaption>{html.escape(caption)}</figcaption></figure>")
    return f"<h3>Chest camera, {html.escape(spec)}</h3>{''.join(figures)}" if figures else ""


def _middle_frame(video: Path):
    """The middle frame of a video as RGB: its packets counted first, then decoded only up to that frame (a 15 s
    episode holds ~750 frames, 170 MB decoded)."""
    import av

    with av.open(str(video)) as container:
        count = sum(1 for packet in container.demux(video=0) if packet.size)
    with av.open(str(video)) as container:
        for index, frame in enumerate(container.decode(video=0)):
            if index == count // 2:
                return frame.to_ndarray(format="rgb24")
    raise ValueError(f"{video} has no decodable frame")


def preset_label(manifest: dict) -> str:
    """The preset whose settings made this artifact (and whether by an earlier code version), or 'no preset'."""
    stage, config = manifest["stage"], manifest["config"]
    for name, preset in PRESETS.items():
        if _made_by(preset, stage, config):
            current = manifest["code_version"] == stage_version(stage)
            return f"preset {name}" + ("" if current else f", earlier code ({manifest['code_version']})")
    return "settings of no preset"


def _made_by(preset: Preset, stage: str, config: dict) -> bool:
    skill = config.get("skill")
    if stage == "to_generation":
        return skill in preset.to_generation and config == preset.to_generation[skill].model_dump(mode="json")
    if stage == "fct_training":
        return config.get("ppo") == preset.fct_settings(str(skill)).model_dump(mode="json")
    if stage == "release":
        return config == preset.release.model_dump(mode="json")
    if stage == "vla_training":
        return config == preset.vla.artifact_config(str(config.get("variant")))
    return False


def _artifact_section(store: ObjectStore, out: Path, markdown: MarkdownIt, manifest: dict, page: str | None,
                      pictures: tuple[str, ...], releases: dict[str, dict], licences: dict[str, None]) -> str:
    stage, digest = manifest["stage"], manifest["digest"]
    folder, key = Path(stage) / digest[:12], f"{artifact_prefix(stage, digest)}/"
    summary = manifest["summary"]
    name = " ".join(str(summary[k]) for k in ("skill", "variant") if k in summary)
    published = [f"{r['name']}@{r['version']}" for r in releases.values() if r["digest"] == digest]
    parts = [f"<section class='artifact'><h3>{html.escape(name or stage)} <code>{digest[:12]}</code>"
             f"{' — ' + ', '.join(published) if published else ''} "
             f"<span class='preset'>({html.escape(preset_label(manifest))})</span></h3>",
             f"<p>code {html.escape(manifest['code_version'])}, seed {manifest['seed']}, created "
             f"{html.escape(manifest['created_at'])}; made from "
             f"{html.escape(', '.join(f'{s} {d[:12]}' for s, d in manifest['upstream'].items()) or 'nothing')}"
             f"</p>"]
    if page is not None and page in manifest["files"]:
        text, _, licence = store.get_bytes(f"{key}{page}").decode().partition(LICENCE_HEADING)
        if licence:
            licences[LICENCE_HEADING.strip() + licence] = None
        parts.append(_demoted(markdown.render(text)).replace('src="card/', f'src="{folder.as_posix()}/card/'))
    else:
        parts.append(_table(summary_items(summary)))
    for picture in pictures:
        if picture in manifest["files"]:
            store.get_file(f"{key}{picture}", out / folder / picture)
            if not picture.startswith("card/"):  # the card's markdown shows its own pictures
                parts.append(f"<img src='{(folder / picture).as_posix()}' alt='{html.escape(picture)}'>")
    parts.append(f"<details><summary>settings</summary>{_table(_flattened(manifest['config']))}</details></section>")
    return "".join(parts)


def _flattened(config: dict, prefix: str = "") -> list[tuple[str, str]]:
    """Nested settings as ("ppo / learning rate", "0.0003") rows."""
    rows = []
    for key, value in config.items():
        name = f"{prefix}{key.replace('_', ' ')}"
        if isinstance(value, dict) and value:
            rows += _flattened(value, f"{name} / ")
        else:
            rows.append((name, json.dumps(value) if isinstance(value, list | dict) else str(value)))
    return rows


def _demoted(page: str) -> str:
    """An artifact's own headings below the report's (h1-h3 -> h4-h6)."""
    for level in (3, 2, 1):
        page = page.replace(f"<h{level}>", f"<h{level + 3}>").replace(f"</h{level}>", f"</h{level + 3}>")
    return page


def _table(rows: list[tuple[str, str]]) -> str:
    return "<table>" + "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in rows) + \
        "</table>"


def _anchor(folder: Path) -> str:
    return "results-" + re.sub(r"[^A-Za-z0-9_-]", "-", folder.name)


def _results_section(folder: Path, out: Path, markdown: MarkdownIt, held: set[str]) -> str:
    """An evaluation folder's tables, figures and the command that made them (its provenance files); a warning
    when the provenance names artifacts (controllers, libraries, releases, planners) that this store lacks."""
    target = out / "results" / folder.name
    parts = [f"<h2 id='{_anchor(folder)}'>Evaluation: {html.escape(folder.name)}</h2>"]
    for name in ("provenance.json", "vla_provenance.json"):
        if (folder / name).is_file():
            text = (folder / name).read_text()
            provenance = json.loads(text)
            parts.append(f"<p>command <code>{html.escape(str(provenance.get('command', '?')))}</code></p>")
            missing = sorted(set(DIGEST.findall(text)) - held)
            if missing:
                parts.append(f"<p class='warning'>{name} names {len(missing)} artifact(s) that are not in this "
                             f"store (e.g. <code>{missing[0][:12]}</code>): these results describe another store's "
                             "controllers, libraries, release or planners, not the ones listed above.</p>")
    for name in EVALUATION_TABLES:
        if (folder / name).is_file():
            parts.append(_demoted(markdown.render((folder / name).read_text())))
    for picture in sorted(folder.glob("*.png")):
        target.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(picture, target / picture.name)
        parts.append(f"<img src='results/{html.escape(folder.name)}/{html.escape(picture.name)}' "
                     f"alt='{html.escape(picture.name)}'>")
    return "".join(parts)
