import pytest

from opt2vla.control.references import ReferenceLibrary
from opt2vla.trajopt.library import Case, solve_group, tables
from schemas.skills import BoxPickupParams
from schemas.trajopt import TrajOptConfig


@pytest.fixture(scope="session")
def library() -> ReferenceLibrary:
    """A small real reference library: two pickup trajectories (8 and 14 N) solved with whole-body TO."""
    cases = [Case("box_pickup", BoxPickupParams(box_mass_kg=1.0), f) for f in (8.0, 14.0)]
    knots, _ = tables(solve_group(cases, TrajOptConfig()))
    return ReferenceLibrary(knots)
