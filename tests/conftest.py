"""Test settings: one thread per library (the other core may be busy), caches inside the run folder."""

import os
import tempfile

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_HOME", os.path.join(tempfile.gettempdir(), "opt2vla-test-hf"))

import torch  # noqa: E402

import opt2vla  # noqa: E402,F401  (chooses the OpenGL backend before mujoco is imported)

torch.set_num_threads(1)

import pyarrow as pa  # noqa: E402
import pytest  # noqa: E402

from opt2vla.control.references import ReferenceLibrary  # noqa: E402
from opt2vla.trajopt.library import Case, solve_group, tables  # noqa: E402
from schemas.skills import BoxPickupParams  # noqa: E402
from schemas.trajopt import TrajOptConfig  # noqa: E402
from tests.cases import short_s  # noqa: E402
from tests.storage.seaweed import s3_server  # noqa: E402,F401  (one SeaweedFS for the whole session)


@pytest.fixture(scope="session")
def library_tables() -> tuple[pa.Table, pa.Table]:
    """The knot and stats tables of two pickup trajectories (8 and 14 N) solved with whole-body TO."""
    cases = [Case("box_pickup", BoxPickupParams(box_mass_kg=1.0), f, duration_s=short_s("box_pickup"))
             for f in (8.0, 14.0)]
    return tables(solve_group(cases, TrajOptConfig()))


@pytest.fixture(scope="session")
def library(library_tables) -> ReferenceLibrary:
    """A small real reference library: ``library_tables``' two pickup trajectories."""
    return ReferenceLibrary(library_tables[0])

