"""Storage fixtures: a `store` fixture that runs the same behaviour tests on the local backend and on S3 (the
shared `s3_server` comes from `tests/storage/seaweed.py`, registered in the root conftest)."""

import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from storage.local import LocalStore
from storage.s3 import S3Store
from tests.storage.seaweed import S3Server


@pytest.fixture(params=["local", "s3"])
def backend(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture
def store(backend: str, request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[LocalStore | S3Store]:
    """The same store behaviour on both backends: a fresh local root, or a fresh prefix in the test bucket."""
    if backend == "local":
        yield LocalStore(tmp_path / "store")
        return
    server: S3Server = request.getfixturevalue("s3_server")
    prefix = f"test-{uuid.uuid4().hex[:12]}"
    yield server.store(prefix)
    server.store().delete_prefix(prefix)
