"""`opt2vla serve`: the server comes up, every stage is a deployment, and a run triggered through the API
completes."""

import os
import signal
import subprocess
import sys
import time
import urllib.request

from flows.server import free_port
from storage import list_artifacts, open_store
from storage.releases import list_releases


def _wait_for(predicate, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out waiting for {what}")
        time.sleep(0.5)


def test_served_factory_deployment_runs_to_completion(tmp_path):
    port = free_port()
    store = tmp_path / "store"
    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")}
    env["PREFECT_HOME"] = str(tmp_path / "prefect")
    serve = subprocess.Popen(
        [sys.executable, "-m", "opt2vla.cli", "serve", "--port", str(port), "--schedule", "off",
         "--preset", "smoke", "--store", str(store)],
        env=env, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )
    api = f"http://127.0.0.1:{port}/api"
    try:
        def served() -> bool:
            try:
                request = urllib.request.Request(f"{api}/deployments/filter", data=b"{}", method="POST",
                                                 headers={"Content-Type": "application/json"})
                with urllib.request.urlopen(request, timeout=2) as response:
                    import json

                    names = {d["name"] for d in json.load(response)}
                    return names >= {"factory", "to_generation", "rollouts", "release", "vla_training",
                                     "vla_evaluation"}
            except OSError:
                return False

        _wait_for(served, 180, "the deployments to be served")
        trigger = subprocess.run(
            [sys.executable, "-c",
             "from prefect.deployments import run_deployment;"
             "run = run_deployment('factory/factory', timeout=600);"
             "print(run.state.type.value)"],
            env={**env, "PREFECT_API_URL": api}, capture_output=True, text=True, timeout=700,
        )
        assert trigger.stdout.strip().splitlines()[-1] == "COMPLETED", trigger.stderr[-3000:]
        skills = {m["summary"]["skill"] for m in list_artifacts(open_store(str(store)), "to_generation")}
        assert skills == {"wipe", "shelf_push", "box_pickup"}
        [record] = list_releases(open_store(str(store)))  # the factory ends in a release
        assert record["name"] == "g1-force-smoke" and record["summary"]["episodes"] == 6
        # the UI is served at the root
        request = urllib.request.Request(f"http://127.0.0.1:{port}/", headers={"Accept": "text/html"})
        with urllib.request.urlopen(request, timeout=5) as response:
            assert response.status == 200
    finally:
        os.killpg(serve.pid, signal.SIGINT)
        try:
            serve.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(serve.pid, signal.SIGKILL)
