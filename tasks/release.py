"""Prefect task of the release stage: rollout shards -> one immutable, versioned dataset release.

The release artifact's digest covers its name and every upstream shard, library and controller digest, so an
unchanged rebuild finds the release it already published instead of minting a new version."""

from __future__ import annotations

from pathlib import Path

from prefect import task
from prefect.artifacts import create_markdown_artifact

from opt2vla import progress
from opt2vla.dataset.release import Shard, assemble_release
from opt2vla.robot.model import asset_dir
from schemas.artifacts import ArtifactRef
from schemas.dataset import ReleaseConfig
from storage import ObjectStore, fetch_artifact, open_store
from storage.artifacts import find_artifact
from storage.atomic import scratch_folder
from storage.releases import (
    RELEASE_STAGE,
    download_and_load,
    list_releases,
    next_version,
    publish_release,
)
from tasks.quiet import quiet_media_and_progress
from tasks.stage import StageArtifact

CONTROLLER_FILES = ("policy.pt", "policy.onnx")
"""The recording controllers as the release carries them: deployable (TorchScript, ONNX). Their training checkpoints
(optimizer state, 4.5 MB each) stay in the controller artifacts that ``provenance/provenance.json`` names by digest."""


def _upstream(shards: dict[str, list[ArtifactRef]], libraries: dict[str, ArtifactRef],
              controllers: dict[str, ArtifactRef]) -> dict[str, str]:
    up = {f"rollouts/{s}/{i}": r.digest for s, refs in shards.items() for i, r in enumerate(refs)}
    return up | {f"to_generation/{s}": r.digest for s, r in libraries.items()} | {
        f"fct_training/{s}": r.digest for s, r in controllers.items()}


def release_artifact(config: ReleaseConfig, shards, libraries, controllers) -> StageArtifact:
    return StageArtifact(RELEASE_STAGE, config.model_dump(mode="json"),
                         _upstream(shards, libraries, controllers))


@task(name="build-release", task_run_name="release {config.name}", log_prints=False)
def build_release(config: ReleaseConfig, preset: str, seed: int, shards: dict[str, list[ArtifactRef]],
                  libraries: dict[str, ArtifactRef], controllers: dict[str, ArtifactRef], store_url: str,
                  version: str | None = None) -> dict:
    """Aggregate, export, card, publish. Returns the version record (an existing one if nothing changed) with
    ``change``: "unchanged", or what differs from the latest version before it (`release_headline` says it).

    ``log_prints`` off: ``datasets`` hashes the GR00T export's generator with dill, which reads the bytecode that
    ``dis`` prints into a captured stdout; under Prefect's print-to-log that disassembly went to the run log
    instead (and dill found no globals)."""
    quiet_media_and_progress()
    store = open_store(store_url)
    artifact = release_artifact(config, shards, libraries, controllers)
    records = [r for r in list_releases(store, config.name) if "problem" not in r]
    published = [r for r in records if r["digest"] == artifact.digest]
    if published and version in (None, published[-1]["version"]):
        return published[-1] | {"change": "unchanged"}
    latest = [r for r in records if r["latest"]]
    previous = find_artifact(store, RELEASE_STAGE, latest[0]["digest"]) if latest else None
    change = ("first version" if not latest else "its predecessor's artifact is not in the store" if previous is None
              else upstream_change(previous["upstream"], artifact.upstream))
    built = artifact.existing(store_url)
    if built is None:
        with scratch_folder() as tmp:
            summary = _build(Path(tmp), store, config, preset, seed, shards, libraries, controllers, store_url,
                             artifact)
    else:
        summary = built.summary
    record = publish_release(store, config.name, version or next_version(store, config.name), artifact.digest,
                             summary)
    record = record | {"change": change}
    create_markdown_artifact(release_markdown(record, store),
                             key=f"release-{config.name.replace('_', '-').replace('.', '-')}")
    return record


def upstream_change(before: dict[str, str], after: dict[str, str]) -> str:
    """Which inputs differ between two releases' upstream digests, by stage: "rollouts: wipe/0, wipe/1; ..."."""
    changed: dict[str, list[str]] = {}
    for key in sorted(set(before) | set(after)):
        if before.get(key) != after.get(key):
            stage, _, what = key.partition("/")
            changed.setdefault(stage, []).append(what + ("" if key in after else " (dropped)"))
    return "; ".join(f"{stage}: {', '.join(items)}" for stage, items in changed.items()) or "same inputs"


def summary_line(summary: dict) -> str:
    """A release summary in words: "36 episodes, 12636 frames, 368.8 MB; success 100 %, falls 0 %; yield ..."."""
    yields = ", ".join(f"{skill} {y:.0%}" for skill, y in sorted(summary.get("yield", {}).items()))
    return (f"{summary['episodes']} episodes, {summary['frames']} frames, {summary.get('bytes', 0) / 1e6:.1f} MB; "
            f"success {summary['success_rate']:.0%}, falls {summary['fall_rate']:.0%}; yield {yields}")


def release_headline(record: dict) -> str:
    """One line a scheduled rebuild's user reads: ``unchanged: NAME@vN`` or ``new: NAME@vN (what changed)``."""
    spec = f"{record['name']}@{record['version']}"
    change = record.get("change", "unchanged")
    return f"unchanged: {spec}" if change == "unchanged" else f"new: {spec} ({change})"


def release_markdown(record: dict, store: ObjectStore) -> str:
    """A release's summary as the Prefect UI shows it: counts, yield per skill, and how to download and load it."""
    spec, summary = f"{record['name']}@{record['version']}", record["summary"]
    download, load = download_and_load(record, store)
    rows = "".join(f"| {skill} | {y:.0%} |\n" for skill, y in sorted(summary.get("yield", {}).items()))
    title = "Unchanged" if record.get("change", "unchanged") == "unchanged" else "Released"
    return (f"# {title} {spec}\n\n"
            f"{summary['episodes']} episodes, {summary['frames']} frames, task success "
            f"{summary['success_rate']:.0%}, falls {summary['fall_rate']:.0%}, digest `{record['digest'][:12]}`.\n\n"
            f"| skill | yield (successes / attempts) |\n|---|---|\n{rows}\n"
            f"Download: `{download}`\n\nLoad: `{load}`\n")


def _build(tmp: Path, store: ObjectStore, config: ReleaseConfig, preset: str, seed: int, shards, libraries,
           controllers, store_url: str, artifact: StageArtifact) -> dict:
    """Fetch the shards and the provenance files, assemble the release folder, write it as the release artifact."""
    refs = [(skill, i, ref) for skill, skill_refs in shards.items() for i, ref in enumerate(skill_refs)]
    fetched = [Shard(skill, ref.digest, fetch_artifact(store, "rollouts", ref.digest, tmp / "shards" / f"{skill}-{i}"))
               for skill, i, ref in progress.track(refs, f"release {config.name}: shards fetched")]
    files = {f"{skill}_to_library.parquet": f"{ref.key_prefix}library.parquet" for skill, ref in libraries.items()}
    files |= {f"{skill}_fct_{name}": f"{ref.key_prefix}{name}" for skill, ref in controllers.items()
              for name in CONTROLLER_FILES}
    (tmp / "provenance").mkdir()
    for name, key in files.items():
        store.get_file(key, tmp / "provenance" / name)
    provenance = {"code_version": artifact.code_version, "preset": preset, "seed": seed, "digests": artifact.upstream}
    out = tmp / "release"
    out.mkdir()
    summary = assemble_release(fetched, out, config.name, provenance,
                               {name: tmp / "provenance" / name for name in files},
                               asset_dir().joinpath("LICENSE").read_text(), tmp / "validation")
    with artifact.writer(store_url, seed) as writer:
        for path in sorted(p for p in out.rglob("*") if p.is_file()):
            writer.add_file(path.relative_to(out).as_posix(), path)
        writer.summary.update(summary)
    return summary
