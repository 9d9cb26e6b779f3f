"""`opt2vla serve`: the server comes up, every stage is a deployment, a run triggered through the API completes,
and the factory's cron schedule produces runs that rebuild nothing when nothing changed."""

import subprocess
import sys
import urllib.request

import pytest

from storage import list_artifacts, open_store
from storage.releases import list_releases
from tests.flows.served import Served, serve, wait_for

FAST_SCHEDULER = {"PREFECT_SERVER_SERVICES_SCHEDULER_LOOP_SECONDS": "2"}
"""The server's scheduler looks for due schedules every 2 s instead of every minute."""


def _factory_runs(served: Served, state: str | None = None) -> list[dict]:
    [deployment] = [d for d in served.post("deployments/filter", {}) if d["name"] == "factory"]
    body: dict = {"deployments": {"id": {"any_": [deployment["id"]]}}}
    if state:
        body["flow_runs"] = {"state": {"type": {"any_": [state]}}}
    return served.post("flow_runs/filter", body)


def _artifact_digests(store) -> set[str]:
    return {m["digest"] for stage in ("to_generation", "fct_training", "rollouts", "release")
            for m in list_artifacts(store, stage)}


# Its phases carry their own bounds (two server starts of 180 s, the API's run 700 s, the schedule 60 + 240 s): the
# suite's 600 s per test cut it short in a CI run (here: 307 s alone, 563 s beside one training job).
@pytest.mark.timeout(1500)
def test_served_factory_runs_from_the_api_then_on_its_schedule_as_a_cache_hit(tmp_path):
    store_path = tmp_path / "store"
    with serve(tmp_path, "smoke", store_path, server_settings=FAST_SCHEDULER) as served:
        trigger = subprocess.run(
            [sys.executable, "-c",
             "from prefect.deployments import run_deployment;"
             "run = run_deployment('factory/factory', timeout=600);"
             "print(run.state.type.value)"],
            env={**served.env, "PREFECT_API_URL": served.api}, capture_output=True, text=True, timeout=700,
        )
        assert trigger.stdout.strip().splitlines()[-1] == "COMPLETED", trigger.stderr[-3000:]
        store = open_store(str(store_path))
        skills = {m["summary"]["skill"] for m in list_artifacts(store, "to_generation")}
        assert skills == {"wipe", "shelf_push", "box_pickup"}
        [record] = list_releases(store)  # the factory ends in a release
        assert record["name"] == "g1-force-smoke" and record["summary"]["episodes"] == 6
        request = urllib.request.Request(f"{served.ui}/", headers={"Accept": "text/html"})
        with urllib.request.urlopen(request, timeout=5) as response:  # the UI is served at the root
            assert response.status == 200
        # --schedule off: the scheduler had time to act, and only the API's run exists
        assert [r["state_type"] for r in _factory_runs(served)] == ["COMPLETED"]
        before = len(served.post("flow_runs/filter", {}))
        beside = subprocess.run([sys.executable, "-m", "cli", "stage", "to", "--preset", "smoke", "--store",
                                 str(store_path)], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                                env={k: v for k, v in served.env.items() if k != "PREFECT_API_URL"})
        assert beside.returncode == 0, beside.stderr[-2000:]
        assert f"using the Prefect server of the running `opt2vla serve`: {served.ui}" in beside.stderr
        assert len(served.post("flow_runs/filter", {})) > before  # the stage ran on serve's server: in its UI
    digests = _artifact_digests(store)

    with serve(tmp_path, "smoke", store_path, schedule="* * * * *", server_settings=FAST_SCHEDULER) as served:
        wait_for(lambda: _factory_runs(served, "SCHEDULED"), 60, "the cron schedule to produce runs")
        wait_for(lambda: [r for r in _factory_runs(served, "COMPLETED") if r["auto_scheduled"]], 240,
                 "a scheduled run to complete")
    assert list_releases(store) == [record]  # nothing new published
    assert _artifact_digests(store) == digests  # every stage was a cache hit
