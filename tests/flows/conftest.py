import pytest

from flows.server import prefect_server


@pytest.fixture(scope="session")
def prefect_api(tmp_path_factory):
    """One local Prefect server for the flow tests (ephemeral mode would start one per worker process)."""
    with prefect_server(tmp_path_factory.mktemp("prefect")) as url:
        yield url
