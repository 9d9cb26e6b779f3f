"""The TO stage into a real S3 server (SeaweedFS), and the one-line errors a user can cause with a store."""

import os
import subprocess
import sys
import uuid

import pytest

CLI = [sys.executable, "-m", "cli"]


def _env(s3_server, secret: str | None = None, **extra: str) -> dict[str, str]:
    return {**os.environ, "AWS_ACCESS_KEY_ID": s3_server.access_key,
            "AWS_SECRET_ACCESS_KEY": secret or s3_server.secret_key, "AWS_DEFAULT_REGION": s3_server.region, **extra}


def test_stage_to_publishes_to_s3_and_verifies(prefect_api, s3_server):
    store = f"s3://{s3_server.bucket}/factory-{uuid.uuid4().hex[:8]}"
    args = ["--store", store, "--s3-endpoint-url", s3_server.endpoint_url]
    env = _env(s3_server, PREFECT_API_URL=prefect_api)
    done = subprocess.run([*CLI, "stage", "to", "--preset", "smoke", "--skill", "box_pickup", *args],
                          env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    listed = subprocess.run([*CLI, "artifacts", "list", "--json", *args], env=env, capture_output=True, text=True)
    import json

    (manifest,) = json.loads(listed.stdout.strip().splitlines()[-1])
    assert manifest["summary"]["skill"] == "box_pickup" and manifest["summary"]["valid"] == 2
    verified = subprocess.run([*CLI, "artifacts", "verify", "to_generation", manifest["digest"][:12], *args],
                              env=env, capture_output=True, text=True)
    assert verified.returncode == 0 and "ok:" in verified.stderr
    assert s3_server.secret_key not in done.stdout + done.stderr + listed.stdout


@pytest.mark.parametrize(
    ("args", "secret", "expected"),
    [
        (["--store", "s3://factory-test/x"], "wrong-secret", "credentials were refused"),
        (["--store", "s3://no-such-bucket/x"], None, "does not exist"),
        (["--store", "ftp://host/x"], None, "unsupported store URL"),
        (["--preset", "huge"], None, "unknown preset 'huge'"),
    ],
)
def test_store_and_config_errors_are_one_line(s3_server, tmp_path, args, secret, expected):
    env = _env(s3_server, secret)
    done = subprocess.run([*CLI, "factory", "--s3-endpoint-url", s3_server.endpoint_url, *args], env=env,
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 2
    assert expected in done.stderr and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert "wrong-secret" not in done.stderr
    assert not (tmp_path / ".factory").exists()  # nothing written before the error


def test_unknown_stage_is_refused():
    done = subprocess.run([*CLI, "stage", "sweep"], capture_output=True, text=True)
    assert done.returncode != 0 and "No such command" in done.stderr
