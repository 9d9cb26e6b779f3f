"""Bad input fails first, in one line: each case is refused before any work with one line naming the problem, a
non-zero exit, nothing written and no traceback (unless --debug), the expensive commands within seconds; a hostile
release or artifact cannot make `pull`, `fetch` or `verify` reach outside their folder."""

import json
import os
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from storage import open_store
from tests.storage.seaweed import READ_ONLY_ACCESS_KEY, READ_ONLY_SECRET_KEY
from tests.storage.test_untrusted_input import hostile_release

CLI = [sys.executable, "-m", "cli"]
EXPENSIVE_S = 5.0


def refused(*args: str, cwd: Path, env: dict[str, str] | None = None, expected: str) -> float:
    """Run the CLI, assert the one-line refusal and that nothing was written under `cwd`; return the seconds taken."""
    before = sorted(cwd.rglob("*"))
    start = time.perf_counter()
    done = subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=120, cwd=cwd,
                          env={**os.environ, **(env or {})})
    elapsed = time.perf_counter() - start
    assert done.returncode != 0, done.stderr
    assert "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert expected in done.stderr and done.stdout == "", done.stderr
    assert sorted(cwd.rglob("*")) == before
    return elapsed


@pytest.fixture
def regular_file(tmp_path: Path) -> Path:
    path = tmp_path / "not-a-folder"
    path.write_text("x")
    return path


@pytest.mark.parametrize("command", [["artifacts", "list"], ["dataset", "list"]])
def test_a_store_that_is_a_regular_file_is_refused(tmp_path, regular_file, command):
    refused(*command, "--store", str(regular_file), cwd=tmp_path, expected="is a file, not a folder")


def test_a_stage_on_a_regular_file_store_fails_before_solving(tmp_path, regular_file):
    elapsed = refused("stage", "to", "--preset", "smoke", "--skill", "box_pickup", "--store", str(regular_file),
                      cwd=tmp_path, expected="is a file, not a folder")
    assert elapsed < EXPENSIVE_S


def test_a_malformed_endpoint_url_is_one_line(tmp_path):
    refused("dataset", "list", "--store", "s3://factory-test/x", "--s3-endpoint-url", "not a url", cwd=tmp_path,
            expected="invalid S3 endpoint URL 'not a url'")


def test_a_read_only_s3_key_fails_before_the_stage(s3_server, tmp_path):
    prefix = f"read-only-{uuid.uuid4().hex[:8]}"
    args = ["--store", f"s3://{s3_server.bucket}/{prefix}", "--s3-endpoint-url", s3_server.endpoint_url]
    env = {"AWS_ACCESS_KEY_ID": READ_ONLY_ACCESS_KEY, "AWS_SECRET_ACCESS_KEY": READ_ONLY_SECRET_KEY,
           "AWS_DEFAULT_REGION": s3_server.region}
    elapsed = refused("stage", "to", "--preset", "smoke", "--skill", "box_pickup", *args, cwd=tmp_path, env=env,
                      expected="may not write")
    assert elapsed < EXPENSIVE_S
    assert not [k for k in s3_server.all_keys() if k.startswith(f"{prefix}/")]
    listed = subprocess.run([*CLI, "artifacts", "list", "--json", *args], capture_output=True, text=True,
                            env={**os.environ, **env}, timeout=60)
    assert listed.returncode == 0 and json.loads(listed.stdout) == []  # reading stays allowed
    assert READ_ONLY_SECRET_KEY not in listed.stderr


def test_a_bad_release_version_fails_before_the_stage(tmp_path):
    elapsed = refused("stage", "release", "--preset", "smoke", "--version", "../../evil", cwd=tmp_path,
                      expected="invalid version '../../evil'")
    assert elapsed < EXPENSIVE_S


def test_a_bad_cron_schedule_is_refused_before_the_server_starts(tmp_path):
    refused("serve", "--schedule", "every monday", "--store", str(tmp_path / "store"), cwd=tmp_path,
            expected="--schedule 'every monday' is not a cron string")


@pytest.mark.parametrize(("cluster", "expected"), [
    ("10.1.2.3", "--cluster '10.1.2.3' is not a Dask scheduler address"),
    ("tcp://10.1.2.3:8786", "give a shared store (--store s3://bucket/prefix)"),  # remote workers, local store
])
def test_a_bad_cluster_is_refused_before_any_work(tmp_path, cluster, expected):
    for command in (["factory"], ["stage", "to"], ["stage", "rollouts"]):
        refused(*command, "--preset", "smoke", "--cluster", cluster, "--store", str(tmp_path / "store"),
                cwd=tmp_path, expected=expected)


def test_scene_render_into_a_regular_file_is_refused(tmp_path, regular_file):
    refused("scene", "render", "wipe", "--out", str(regular_file / "x.png"), cwd=tmp_path,
            expected="is not a folder")


def test_an_empty_digest_is_refused(tmp_path):
    refused("artifacts", "show", "to_generation", "", cwd=tmp_path, expected="digest '' is not a digest")


def test_verify_does_not_read_outside_the_folder(tmp_path):
    pulled = tmp_path / "pulled"
    pulled.mkdir()
    (pulled / ".opt2vla-release.json").write_text("{}")
    (pulled / "manifest.json").write_text(json.dumps({"files": {"../../../etc/passwd": {"size": 1, "sha256": "0"}}}))
    refused("dataset", "verify", str(pulled), cwd=tmp_path, expected="lists a bad file name")


def _hostile_store(backend: str, s3_server, tmp_path: Path) -> tuple[list[str], dict[str, str], dict]:
    """A store holding a hand-crafted hostile release: (CLI store arguments, environment, release record)."""
    if backend == "local":
        url, env = str(tmp_path / "store"), {}
        store = open_store(url)
    else:
        prefix = f"hostile-{uuid.uuid4().hex[:8]}"
        url = f"s3://{s3_server.bucket}/{prefix}"
        env = {"AWS_ACCESS_KEY_ID": s3_server.access_key, "AWS_SECRET_ACCESS_KEY": s3_server.secret_key,
               "AWS_DEFAULT_REGION": s3_server.region, "AWS_ENDPOINT_URL_S3": s3_server.endpoint_url}
        store = s3_server.store(prefix)
    return ["--store", url], env, hostile_release(store, "../../escaped.txt")


@pytest.mark.parametrize("backend", ["local", "s3"])
def test_pull_and_fetch_of_a_hostile_release_write_nothing(backend, request, tmp_path):
    s3_server = request.getfixturevalue("s3_server") if backend == "s3" else None
    work = tmp_path / "work"
    work.mkdir()
    args, env, record = _hostile_store(backend, s3_server, work)
    refused("dataset", "pull", "g1-evil", "--to", str(work / "deep" / "pulled"), *args, cwd=tmp_path, env=env,
            expected="lists a bad file name")
    refused("artifacts", "fetch", "release", record["digest"][:12], "--to", str(work / "deep" / "fetched"), *args,
            cwd=tmp_path, env=env, expected="lists a bad file name")
    assert not (work / "deep").exists() and not list(tmp_path.rglob("escaped.txt"))


def test_debug_and_its_environment_variable_show_the_traceback(tmp_path):
    pulled = tmp_path / "pulled"
    pulled.mkdir()
    (pulled / ".opt2vla-release.json").write_text("{}")
    (pulled / "manifest.json").write_text("[]")
    plain = refused("dataset", "verify", str(pulled), cwd=tmp_path, expected="has no 'files' table")
    assert plain < EXPENSIVE_S
    for switch, env in ((["--debug"], {}), ([], {"OPT2VLA_DEBUG": "1"})):
        done = subprocess.run([*CLI, *switch, "dataset", "verify", str(pulled)], capture_output=True, text=True,
                              env={**os.environ, **env}, timeout=60)
        assert done.returncode != 0 and "Traceback" in done.stderr and "has no 'files' table" in done.stderr


def test_a_tampered_artifact_folder_is_refused_and_nothing_is_stored(tmp_path):
    folder = tmp_path / "committed"
    folder.mkdir()
    (folder / "policy.pt").write_bytes(b"abc")
    (folder / "manifest.json").write_text(json.dumps({
        "stage": "fct_training", "digest": "0" * 64, "code_version": "v1", "config": {}, "upstream": {}, "seed": 0,
        "summary": {}, "files": {"policy.pt": {"size": 3, "sha256": "0" * 64}}}))
    refused("artifacts", "put", str(folder), "--store", str(tmp_path / "store"), cwd=tmp_path,
            expected="file 'policy.pt' in")
