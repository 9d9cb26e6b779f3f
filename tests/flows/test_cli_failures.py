"""A stage that fails inside Prefect is reported by the CLI like any bad input: Prefect's log lines without
tracebacks, then one error line (Prefect may still log its
shutdown after it) and a non-zero exit; --debug brings the tracebacks back."""

import os
import subprocess
import sys

from schemas.presets import get_preset
from storage import open_store
from storage.artifacts import manifest_key
from tasks.to_generation import STAGE, library_artifact

CLI = [sys.executable, "-m", "cli"]


def test_a_failing_stage_ends_in_one_error_line_without_tracebacks(prefect_api, tmp_path):
    store = tmp_path / "store"
    digest = library_artifact(get_preset("smoke").to_generation["box_pickup"]).digest
    open_store(str(store)).put_bytes(manifest_key(STAGE, digest), b"{not json")  # the stage's cache lookup fails
    env = {**os.environ, "PREFECT_API_URL": prefect_api}
    env.pop("OPT2VLA_DEBUG", None)
    args = ["stage", "to", "--preset", "smoke", "--skill", "box_pickup", "--store", str(store)]
    done = subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=300, cwd=tmp_path, env=env)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr[-3000:]
    [error] = [line for line in done.stderr.splitlines() if line.startswith("error:")]
    assert error.startswith("error: manifest ") and error.endswith("is not valid JSON")
    debug = subprocess.run([*CLI, "--debug", *args], capture_output=True, text=True, timeout=300, cwd=tmp_path,
                           env=env)
    assert debug.returncode != 0 and "Traceback" in debug.stderr
