"""The recorded behaviour of each stage version (``stage_behaviour.json``), and the check that a stage's probe still
gives it: how ``opt2vla/provenance.py``'s explicit versions stay honest.

A probe runs a stage's own code on a small fixed input and returns a few numbers (sums over its outputs) and
labels. While a stage's version is unchanged, the probe must give what was recorded for it; a new version has its
probe recorded with ``OPT2VLA_RECORD_BEHAVIOUR=1 make test`` (or the stage's test alone), which writes only stages
whose recorded version differs from the current one, never over the record of an unchanged version.

The probes are short (a few control seconds, one or two optimisation steps), so float differences between machines
stay far below the tolerance while any change of what a stage computes moves them past it.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from opt2vla.provenance import stage_version

GOLDEN = Path(__file__).with_name("stage_behaviour.json")
RECORD = os.environ.get("OPT2VLA_RECORD_BEHAVIOUR") == "1"
RTOL, ATOL = 1e-4, 1e-6

Probe = dict[str, float | int | str | bool | None]


def sums(prefix: str, values) -> Probe:
    """``prefix.sum`` and ``prefix.abs``: the sum and the sum of magnitudes of an array (finite values only)."""
    array = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(array)):
        raise AssertionError(f"{prefix}: non-finite values in a probe")
    return {f"{prefix}.sum": float(array.sum()), f"{prefix}.abs": float(np.abs(array).sum())}


def _differs(recorded, probed) -> bool:
    if isinstance(recorded, float) or isinstance(probed, float):
        if recorded is None or probed is None:
            return recorded is not probed
        return not math.isclose(float(recorded), float(probed), rel_tol=RTOL, abs_tol=ATOL)
    return recorded != probed


def check_behaviour(stage: str, probe: Probe) -> None:
    """Fail, saying what to do, when ``probe`` differs from the behaviour recorded for ``stage``'s version."""
    version = stage_version(stage)
    golden = json.loads(GOLDEN.read_text()) if GOLDEN.is_file() else {}
    entry = golden.get(stage)
    record = f"OPT2VLA_RECORD_BEHAVIOUR=1 pytest {Path(__file__).parent.name} -k stage_versions"
    if entry is None or entry["version"] != version:
        if RECORD:
            golden[stage] = {"version": version, "probe": probe}
            GOLDEN.write_text(json.dumps(golden, indent=1, sort_keys=True) + "\n")
            return
        pytest.fail(f"stage {stage} is at version {version!r}, its behaviour is recorded for "
                    f"{entry and entry['version']!r}: record the new version's with `{record}`")
    changed = {key: (entry["probe"].get(key), probe.get(key)) for key in sorted(set(entry["probe"]) | set(probe))
               if _differs(entry["probe"].get(key), probe.get(key))}
    if changed:
        shown = "; ".join(f"{key}: recorded {a!r}, now {b!r}" for key, (a, b) in list(changed.items())[:4])
        pytest.fail(f"stage {stage} computes something else under the same version {version!r} ({len(changed)} "
                    f"values changed: {shown}). If that is meant, bump STAGE_VERSIONS[{stage!r}] in "
                    f"opt2vla/provenance.py (its artifacts and everything downstream are rebuilt) and run `{record}`; "
                    f"if it is not (a refactor), the refactor changed behaviour.")
