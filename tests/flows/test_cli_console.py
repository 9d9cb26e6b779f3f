"""What a stage prints on the console: progress and one line per finished step by default (Prefect's own log lines
stay in the run logs), everything with --verbose; the progress also reaches the UI as a progress artifact."""

import asyncio
import os
import subprocess
import sys

CLI = [sys.executable, "-m", "cli"]


def _progress_artifacts(api: str, key: str) -> list:
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.filters import ArtifactFilter, ArtifactFilterKey

    async def read():
        async with get_client() as client:
            return await client.read_artifacts(artifact_filter=ArtifactFilter(key=ArtifactFilterKey(any_=[key])))

    os.environ["PREFECT_API_URL"] = api
    return asyncio.run(read())


def test_a_stage_prints_its_steps_not_prefects_log_and_verbose_prints_both(prefect_api, tmp_path):
    env = {**os.environ, "PREFECT_API_URL": prefect_api}
    env.pop("OPT2VLA_VERBOSE", None)
    env.pop("OPT2VLA_DEBUG", None)
    args = ["stage", "to", "--preset", "smoke", "--skill", "box_pickup", "--store", str(tmp_path / "store")]
    done = subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=600, cwd=tmp_path, env=env)
    assert done.returncode == 0, done.stderr[-3000:]
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert any(line.startswith("box_pickup: published reference library") for line in lines), lines
    assert not [line for line in lines if "| INFO" in line], lines  # no "Beginning flow run", no task chatter
    assert len(lines) <= 4, lines  # the step line and the result line (bars are transient)
    [artifact] = [a for a in _progress_artifacts(prefect_api, "to-generation-progress") if a.data == 100.0][-1:]
    assert artifact.description == "trajectory groups solved"

    verbose = subprocess.run([*CLI, "--verbose", *args], capture_output=True, text=True, timeout=600, cwd=tmp_path,
                             env=env)
    assert verbose.returncode == 0, verbose.stderr[-3000:]
    assert "| INFO" in verbose.stderr and "box_pickup: cached reference library" in verbose.stderr
