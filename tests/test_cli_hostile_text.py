"""Untrusted text and damaged records, as a hostile tester tried them: paths, store keys and record fields print as
themselves (never as rich markup); a corrupt record fails in one line naming the file, and does not hide the others;
what `dataset info` prints is checked against the manifest; a secret in the endpoint URL is never printed, whatever
its source; a card's HTML is escaped in the report."""

import json
import os
import re
import subprocess
from pathlib import Path

import pytest

from opt2vla.report import write_report
from storage import open_store, write_artifact
from storage.releases import RELEASE_STAGE, publish_release
from tests.test_cli import CLI, _publish, run
from tests.test_cli_bad_input import refused

WIPE = {"skill": "wipe", "band": "firm"}


@pytest.fixture
def released(tmp_path: Path) -> Path:
    """A local store with g1-x@v1 and g1-x@v2 (latest)."""
    store = open_store(str(tmp_path / "store"))
    _publish(store, "v1", [WIPE, WIPE], 78)
    _publish(store, "v2", [WIPE, {"skill": "wipe", "band": "strong"}], 80, failed_attempts=2)
    return tmp_path / "store"


def _version_record(store: Path, version: str) -> Path:
    return store / "releases" / "g1-x" / "versions" / f"{version}.json"


def test_a_destination_with_markup_in_its_name_is_pulled_and_named_as_it_is(released, tmp_path):
    dest = tmp_path / "p_br[/b]"
    done = run("dataset", "pull", "g1-x", "--to", str(dest), "--format", "lerobot", "--store", str(released))
    assert done.returncode == 0, done.stderr
    assert f"in {dest}:" in done.stderr and "root='" + str(dest / "lerobot") in done.stdout
    assert (dest / "meta" / "quality.json").is_file()


def test_a_record_field_with_markup_lists_as_text(released):
    record = json.loads(_version_record(released, "v1").read_text())
    _version_record(released, "v1").write_text(json.dumps(record | {"created": "[/x][bold]"}))
    done = run("dataset", "list", "--store", str(released))
    assert done.returncode == 0, done.stderr
    assert "[/x][bold]" in done.stdout and "g1-x@v2" in done.stdout  # the table is the answer: on stdout


def test_a_verify_problem_names_a_file_with_markup_as_it_is(released, tmp_path):
    dest = tmp_path / "pulled"
    assert run("dataset", "pull", "g1-x", "--to", str(dest), "--store", str(released)).returncode == 0
    manifest = json.loads((dest / "manifest.json").read_text())
    name = "lerobot/[bold]hidden[/bold].parquet"
    manifest["files"][name] = {"size": 1, "sha256": "0" * 64}
    (dest / "manifest.json").write_text(json.dumps(manifest))
    done = run("dataset", "verify", str(dest))
    assert done.returncode == 1 and f"missing file '{name}'" in done.stderr


@pytest.mark.parametrize(("damage", "expected"), [
    ('{"name": "g1-x", "vers', "is not valid JSON"),
    ("[1, 2]", "is not a JSON object (found list)"),
    ('{"name": "g1-x", "version": "v1", "created": "2026", "summary": {}}', "lacks digest"),
])
def test_a_corrupt_version_record_is_named_and_does_not_hide_the_others(released, tmp_path, damage, expected):
    _version_record(released, "v1").write_text(damage)
    listed = run("dataset", "list", "--store", str(released))
    assert listed.returncode == 1 and "g1-x@v2" in listed.stdout
    [line] = listed.stderr.strip().splitlines()
    assert "releases/g1-x/versions/v1.json" in line and expected in line
    refused("dataset", "info", "g1-x@v1", "--store", str(released), cwd=tmp_path,
            expected=f"releases/g1-x/versions/v1.json' in file://{released} {expected}")
    assert run("dataset", "info", "g1-x@v2", "--store", str(released)).returncode == 0


def test_a_corrupt_latest_pointer_is_named(released, tmp_path):
    (released / "releases" / "g1-x" / "latest.json").write_text("{")
    refused("dataset", "info", "g1-x", "--store", str(released), cwd=tmp_path,
            expected="releases/g1-x/latest.json' in")
    assert run("dataset", "info", "g1-x@v1", "--store", str(released)).returncode == 0


def test_info_refuses_a_quality_file_that_does_not_match_the_manifest(released, tmp_path):
    digest = json.loads(_version_record(released, "v2").read_text())["digest"]
    quality = released / "artifacts" / RELEASE_STAGE / digest / "meta" / "quality.json"
    quality.write_text(quality.read_text().replace('"episodes": 2', '"episodes": 200'))
    refused("dataset", "info", "g1-x", "--store", str(released), cwd=tmp_path,
            expected="file 'meta/quality.json' of release g1-x@v2")


def test_a_damaged_pull_marker_is_named(released, tmp_path):
    dest = tmp_path / "pulled"
    dest.mkdir()
    (dest / ".opt2vla-release.json").write_text("[1, 2]")
    refused("dataset", "pull", "g1-x", "--to", str(dest), "--store", str(released), cwd=tmp_path,
            expected=".opt2vla-release.json is not a JSON object")


def test_info_reads_as_a_summary_without_dicts_or_long_floats(released):
    done = run("dataset", "info", "g1-x", "--store", str(released))
    assert done.returncode == 0, done.stderr
    assert "{" not in done.stdout and not re.search(r"\d\.\d{4,}", done.stdout), done.stdout
    assert "g1-x@v2" in done.stdout and "wipe" in done.stdout and "1.00 N" in done.stdout
    assert "opt2vla dataset pull g1-x@v2" in done.stdout and "LeRobotDataset(" in done.stdout


def test_a_release_spec_without_its_version_is_refused(released, tmp_path):
    refused("dataset", "info", "g1-x@", "--store", str(released), cwd=tmp_path, expected="names no version")


@pytest.mark.parametrize("version", ["v-1", "latest", "v0", "v01"])
def test_versions_that_would_shadow_the_numbered_ones_are_not_published(tmp_path, version):
    refused("stage", "release", "--preset", "smoke", "--version", version, "--store", str(tmp_path / "s"),
            cwd=tmp_path, expected=f"version {version!r} cannot be published")
    store = open_store(str(tmp_path / "direct"))
    with pytest.raises(ValueError, match="cannot be published"):
        publish_release(store, "g1-x", version, "0" * 64, {})


@pytest.mark.parametrize("variable", ["AWS_ENDPOINT_URL_S3", "AWS_ENDPOINT_URL"])
def test_a_secret_in_the_environments_endpoint_url_is_never_printed(tmp_path, variable):
    env = {variable: "http://KEY:SECRET@127.0.0.1:1", "AWS_ACCESS_KEY_ID": "a", "AWS_SECRET_ACCESS_KEY": "b"}
    done = subprocess.run([*CLI, "dataset", "list", "--store", "s3://bucket/x"], capture_output=True, text=True,
                          env={**os.environ, **env}, timeout=60)
    assert done.returncode == 2 and "invalid S3 endpoint URL '***'" in done.stderr
    assert "SECRET" not in done.stderr + done.stdout and "KEY" not in done.stderr


def test_a_query_in_an_s3_url_is_refused_without_echoing_it(tmp_path):
    refused("dataset", "list", "--store", "s3://bucket/prefix?X-Amz-Signature=abc", cwd=tmp_path,
            expected="has a query or fragment")
    done = run("dataset", "list", "--store", "s3://bucket/prefix?X-Amz-Signature=abc")
    assert "abc" not in done.stderr


def test_the_report_escapes_a_cards_html(tmp_path):
    store = open_store(str(tmp_path / "store"))
    with write_artifact(store, stage=RELEASE_STAGE, code_version="test", config={}, seed=0, upstream={}) as writer:
        writer.add_bytes("README.md", b"# Card\n\n<script>alert('x')</script>\n\n<img src=x onerror=alert(1)>\n")
    page = write_report(store, tmp_path / "report").read_text()
    assert "<script>alert" not in page and "<img src=x" not in page
    assert "&lt;script&gt;alert" in page and "<h" in page  # the markdown itself still renders


def test_an_endpoint_that_accepts_but_never_answers_fails_in_seconds(tmp_path):
    import socket
    import time

    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        start = time.monotonic()
        done = subprocess.run([*CLI, "dataset", "list", "--store", "s3://bucket/x", "--s3-endpoint-url",
                               f"http://127.0.0.1:{server.getsockname()[1]}"], capture_output=True, text=True,
                              env={**os.environ, "AWS_ACCESS_KEY_ID": "a", "AWS_SECRET_ACCESS_KEY": "b"}, timeout=120)
        elapsed = time.monotonic() - start
    assert done.returncode == 2 and "accepted the connection but did not answer in time" in done.stderr
    assert elapsed < 30, elapsed
