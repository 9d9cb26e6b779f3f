"""The session's SeaweedFS for every test that talks S3 (`storage/seaweed.py` starts it); the fixture is registered
by the root conftest so that all test folders share one server."""

from collections.abc import Iterator

import pytest

from storage.seaweed import (  # noqa: F401  (re-exported for the tests)
    READ_ONLY_ACCESS_KEY,
    READ_ONLY_SECRET_KEY,
    S3Server,
    free_port,
    seaweed_server,
)


@pytest.fixture(scope="session")
def s3_server() -> Iterator[S3Server]:
    with seaweed_server() as server:
        yield server
