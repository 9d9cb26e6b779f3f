"""The TO stage through Prefect: cached by artifact digest, reruns only what changed, survives being killed.

Prefect reads its settings when first imported, so these tests import it only after the ``prefect_api`` fixture
has pointed the environment at the test server.
"""

import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

import schemas.presets as presets
from schemas.to_generation import ToGenerationConfig, WipeGrid
from storage import list_artifacts, open_store, verify_artifact


def _task_runs(flow_run_id, expected: int, timeout_s: float = 30.0) -> int:
    """The flow run's task runs, once ``expected`` of them are recorded or the timeout passed: tasks that ran in
    the pool's worker processes report their runs to the API asynchronously (a loaded machine read 2 of 4)."""
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.filters import FlowRunFilter, FlowRunFilterId

    deadline = time.monotonic() + timeout_s
    with get_client(sync_client=True) as client:
        while True:
            runs = client.read_task_runs(flow_run_filter=FlowRunFilter(id=FlowRunFilterId(any_=[flow_run_id])))
            if len(runs) >= expected or time.monotonic() > deadline:
                return len(runs)
            time.sleep(0.5)


def test_unchanged_rerun_executes_nothing_and_a_changed_grid_reruns_only_its_skill(prefect_api, tmp_path,
                                                                                      monkeypatch):
    from flows.to_generation import to_generation

    store = str(tmp_path / "store")
    params = dict(preset="smoke", skills=["wipe", "box_pickup"], store=store)
    first = to_generation(**params, return_state=True)
    refs = first.result()
    assert set(refs) == {"wipe", "box_pickup"} and all(r.summary["valid"] == 2 for r in refs.values())
    assert _task_runs(first.state_details.flow_run_id, 4) == 4  # a group and a publish per skill

    again = to_generation(**params, return_state=True)
    assert again.result() == refs
    assert _task_runs(again.state_details.flow_run_id, 0) == 0

    smoke = presets.PRESETS["smoke"]
    changed = smoke.model_copy(update={"to_generation": {
        **smoke.to_generation,
        "wipe": ToGenerationConfig(skill="wipe", grid=WipeGrid(forces_n=(5.0, 10.0))),
    }})
    monkeypatch.setitem(presets.PRESETS, "smoke", changed)
    third = to_generation(**params, return_state=True)
    new_refs = third.result()
    assert new_refs["box_pickup"] == refs["box_pickup"]
    assert new_refs["wipe"].digest != refs["wipe"].digest
    assert _task_runs(third.state_details.flow_run_id, 2) == 2  # one wipe group, one publish
    for manifest in list_artifacts(open_store(store)):
        assert verify_artifact(open_store(store), manifest["stage"], manifest["digest"]) == []


def test_a_deleted_store_is_rebuilt_whatever_prefect_remembers(prefect_api, tmp_path):
    """The store is the one cache: with the store gone and Prefect's records kept, the rerun recomputes the
    artifact (a task result cache keyed on the digest returned a reference to the deleted artifact)."""
    from flows.to_generation import to_generation

    store = tmp_path / "store"
    params = dict(preset="smoke", skills=["box_pickup"], store=str(store))
    ref = to_generation(**params)["box_pickup"]
    shutil.rmtree(store)
    assert to_generation(**params)["box_pickup"].digest == ref.digest
    assert verify_artifact(open_store(str(store)), "to_generation", ref.digest) == []


def test_a_killed_stage_leaves_no_partial_artifact_and_the_rerun_completes(prefect_api, tmp_path):
    store = tmp_path / "store"
    cli = [sys.executable, "-m", "cli", "stage", "to", "--preset", "smoke", "--store", str(store)]
    env = {**os.environ, "PREFECT_API_URL": prefect_api}
    victim = subprocess.Popen(cli, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)
    # Kill the moment the first library is in place: the three are published one after another within about a
    # second once the solves are done, so a fixed delay after the first write let an idle machine finish all three.
    deadline = time.monotonic() + 120
    while not any((store / "artifacts" / "to_generation").glob("*/manifest.json")) and time.monotonic() < deadline:
        time.sleep(0.01)
    os.killpg(victim.pid, signal.SIGKILL)
    assert victim.wait() == -signal.SIGKILL  # killed, not finished before the kill
    opened = open_store(str(store))
    assert len(list_artifacts(opened, "to_generation")) < 3  # the kill landed mid-stage
    for manifest in list_artifacts(opened):
        assert verify_artifact(opened, manifest["stage"], manifest["digest"]) == []
    done = subprocess.run(cli, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    manifests = list_artifacts(opened, "to_generation")
    assert {m["summary"]["skill"] for m in manifests} == {"wipe", "shelf_push", "box_pickup"}
    for manifest in manifests:
        assert verify_artifact(opened, manifest["stage"], manifest["digest"]) == []


@pytest.mark.parametrize("flip_file", ["library.parquet"])
def test_artifacts_verify_names_a_flipped_byte(prefect_api, tmp_path, flip_file):
    from flows.to_generation import to_generation

    store = tmp_path / "store"
    ref = to_generation(preset="smoke", skills=["box_pickup"], store=str(store))["box_pickup"]
    path = store / "artifacts" / "to_generation" / ref.digest / flip_file
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    cli = [sys.executable, "-m", "cli", "artifacts", "verify", "to_generation", ref.digest[:10],
           "--store", str(store)]
    done = subprocess.run(cli, capture_output=True, text=True, timeout=120)
    assert done.returncode == 1
    assert flip_file in done.stderr and "Traceback" not in done.stderr
