"""The release stage end to end on a real S3 server (SeaweedFS): publish, list, pull, load in LeRobot, verify;
an unchanged rebuild reuses everything; a killed shard leaves nothing and its rerun records the same episodes."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from storage import list_artifacts, open_store

CLI = [sys.executable, "-m", "cli"]
RELEASE = ["stage", "release", "--preset", "smoke", "--skill", "box_pickup"]


def _run(args, env, cwd=None, timeout=900):
    return subprocess.run([*CLI, *args], env=env, capture_output=True, text=True, timeout=timeout, cwd=cwd)


def test_release_on_s3_lists_pulls_loads_and_verifies(prefect_api, s3_server, tmp_path):
    store = f"s3://{s3_server.bucket}/release-{uuid.uuid4().hex[:8]}"
    args = ["--store", store, "--s3-endpoint-url", s3_server.endpoint_url]
    env = {**os.environ, "AWS_ACCESS_KEY_ID": s3_server.access_key, "AWS_SECRET_ACCESS_KEY": s3_server.secret_key,
           "AWS_DEFAULT_REGION": s3_server.region, "PREFECT_API_URL": prefect_api}
    first = _run([*RELEASE, *args], env)
    assert first.returncode == 0, first.stderr[-3000:]
    assert "new: g1-force-smoke@v1 (first version)" in first.stderr
    again = _run([*RELEASE, *args], env)  # unchanged: every shard and the release are reused
    assert again.returncode == 0 and "0 to record" in again.stderr
    assert again.stderr.count("unchanged: g1-force-smoke@v1") == 2  # the flow's step line and the command's answer
    assert "new:" not in again.stderr and "Released" not in again.stderr
    listed = json.loads(_run(["dataset", "list", "--json", *args], env).stdout)
    assert [(r["name"], r["version"], r["latest"]) for r in listed] == [("g1-force-smoke", "v1", True)]

    dest = tmp_path / "pulled"
    pulled = _run(["dataset", "pull", "g1-force-smoke", "--to", str(dest), *args], env)
    assert pulled.returncode == 0, pulled.stderr[-2000:]
    assert {p.name for p in dest.iterdir()} >= {"lerobot", "gr00t", "mcap", "README.md", "meta", "provenance"}
    assert json.loads((dest / "gr00t/meta/info.json").read_text())["codebase_version"] == "v2.1"
    assert (dest / "gr00t/meta/modality.json").is_file() and len(list((dest / "mcap").glob("*.mcap"))) == 2
    episodes = [json.loads(line) for line in (dest / "meta/episodes.jsonl").read_text().splitlines()]
    assert all(e["success"] and e["recorder"] == "teacher" for e in episodes)  # success-gated, smoke's recorder
    quality = json.loads((dest / "meta/quality.json").read_text())
    info = json.loads(_run(["dataset", "info", "g1-force-smoke", "--json", *args], env).stdout)
    assert quality["episodes"] == info["episodes"] == 2 and info["skills"] == quality["skills"]
    assert 0 < quality["skills"]["box_pickup"]["yield"] <= 1 and quality["skills"]["box_pickup"]["episodes"] == 2

    from opt2vla.dataset.lerobot_writer import load

    dataset = load(dest / "lerobot", "opt2vla/g1-force-smoke")
    [shard] = list_artifacts(s3_server.store(store.split("/", 3)[3]), "rollouts")
    shard_table = pq.read_table(s3_server.store(store.split("/", 3)[3]).get_file(
        f"artifacts/rollouts/{shard['digest']}/lerobot/data/chunk-000/file-000.parquet", tmp_path / "shard.parquet"))
    assert dataset.num_frames == shard_table.num_rows == shard["summary"]["frames"]
    states = np.stack(shard_table.column("observation.state").to_numpy(zero_copy_only=False))
    for i in (0, dataset.num_frames // 2, dataset.num_frames - 1):
        np.testing.assert_array_equal(dataset[i]["observation.state"].numpy(), states[i])
    assert dataset[0]["task"] in {"Pick up the box firmly.", "Pick up the box strongly.", "Pick up the box gently."}

    assert _run(["dataset", "verify", str(dest)], env).returncode == 0
    victim = next((dest / "mcap").glob("*.mcap"))
    victim.write_bytes(victim.read_bytes()[:-1] + b"\0")
    broken = _run(["dataset", "verify", str(dest)], env)
    assert broken.returncode == 1 and victim.name in broken.stderr

    wrong = _run(["dataset", "pull", "g1-force-smoke", "--to", str(tmp_path / "x"), *args],
                 {**env, "AWS_SECRET_ACCESS_KEY": "wrong-secret"})
    assert wrong.returncode == 2 and len(wrong.stderr.strip().splitlines()) == 1 and "wrong-secret" not in wrong.stderr
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    denied = _run(["dataset", "pull", "g1-force-smoke", "--to", str(locked / "d"), *args], env)
    if os.geteuid() != 0:  # root writes anywhere
        assert denied.returncode == 2 and "cannot write" in denied.stderr


def test_a_killed_shard_leaves_nothing_and_its_rerun_records_the_same_episodes(prefect_api, tmp_path):
    env = {**os.environ, "PREFECT_API_URL": prefect_api, "TMPDIR": str(tmp_path / "tmp")}
    (tmp_path / "tmp").mkdir()
    store = tmp_path / "store"
    args = ["stage", "rollouts", "--preset", "smoke", "--skill", "box_pickup", "--store", str(store)]
    victim = subprocess.Popen([*CLI, *args], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)
    deadline = time.monotonic() + 600
    while not list((tmp_path / "tmp").glob(".storage-tmp-*/shard/lerobot")):  # the shard is recording its episodes
        assert time.monotonic() < deadline and victim.poll() is None
        time.sleep(0.2)
    time.sleep(2.0)
    os.killpg(victim.pid, signal.SIGKILL)
    victim.wait()
    assert list_artifacts(open_store(str(store)), "rollouts") == []
    rerun = _run(args, env)
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    # the uninterrupted run to compare with: the same TO and FCT inputs, the rollouts recorded afresh
    shutil.copytree(store, tmp_path / "clean", ignore=lambda folder, names: ["rollouts"] if "rollouts" in names
                    and Path(folder).name == "artifacts" else [])
    assert list_artifacts(open_store(str(tmp_path / "clean")), "rollouts") == []
    clean = _run([*args[:-1], str(tmp_path / "clean")], env)
    assert clean.returncode == 0, clean.stderr[-3000:]
    [a] = list_artifacts(open_store(str(store)), "rollouts")
    [b] = list_artifacts(open_store(str(tmp_path / "clean")), "rollouts")
    assert a["digest"] == b["digest"]

    def recorded(root, digest):
        folder = root / "artifacts" / "rollouts" / digest
        table = pq.read_table(folder / "lerobot/data/chunk-000/file-000.parquet")
        return json.loads((folder / "episodes.json").read_text()), table.column("observation.state").to_pylist()

    assert recorded(store, a["digest"]) == recorded(tmp_path / "clean", b["digest"])


def test_a_rebuild_says_what_changed_in_words():
    from tasks.release import release_headline, upstream_change

    before = {"rollouts/wipe/0": "a", "rollouts/wipe/1": "b", "fct_training/wipe": "c"}
    after = {"rollouts/wipe/0": "a", "rollouts/wipe/1": "B", "fct_training/wipe": "C", "rollouts/wipe/2": "d"}
    assert upstream_change(before, after) == "fct_training: wipe; rollouts: wipe/1, wipe/2"
    assert upstream_change({**before, "rollouts/box_pickup/0": "e"}, before) == "rollouts: box_pickup/0 (dropped)"
    record = {"name": "g1-x", "version": "v2"}
    assert release_headline(record | {"change": "unchanged"}) == "unchanged: g1-x@v2"
    assert release_headline(record | {"change": "rollouts: wipe/1"}) == "new: g1-x@v2 (rollouts: wipe/1)"
