"""Code versions for artifact digests: a stage's version changes whenever the source it runs changes."""

from __future__ import annotations

import functools
import hashlib
import importlib
from pathlib import Path

from opt2vla import __version__


@functools.cache
def code_version(*modules: str) -> str:
    """``<release>+<hash>``: the hash covers the named modules' sources (every ``.py`` file of a package; sorted,
    path and bytes). Stages name only what they run, so editing another stage's code keeps their artifacts."""
    digest = hashlib.sha256()
    for name in sorted(modules):
        module = importlib.import_module(name)
        source = Path(module.__file__)
        files = sorted(source.parent.rglob("*.py")) if source.name == "__init__.py" else [source]
        top = source.parent.parent if source.name == "__init__.py" else source.parent
        for path in files:
            digest.update(str(path.relative_to(top)).encode())
            digest.update(path.read_bytes())
    return f"{__version__}+{digest.hexdigest()[:12]}"


_SCENES = ("opt2vla.robot", "opt2vla.skills", "opt2vla.geometry", "schemas.skills")
TO_GENERATION_PACKAGES = ("opt2vla.trajopt", *_SCENES, "schemas.trajopt", "schemas.to_generation", "schemas.tables")
# the force-tracking evaluation and the protocol's mean-force tolerance pick the kept DAgger round
FCT_TRAINING_PACKAGES = ("opt2vla.control", "opt2vla.sim.batched", "opt2vla.evaluation.force_tracking",
                         "opt2vla.evaluation.protocol", *_SCENES, "schemas.control")
ROLLOUT_PACKAGES = ("opt2vla.rollouts", "opt2vla.dataset", "opt2vla.control", "opt2vla.sim",
                    "opt2vla.evaluation.force_tracking", *_SCENES, "schemas.dataset", "schemas.control")
RELEASE_PACKAGES = ("opt2vla.dataset", "schemas.dataset")
VLA_FEATURES_PACKAGES = ("opt2vla.vla.encoders", "opt2vla.vla.features")
VLA_TRAINING_PACKAGES = ("opt2vla.vla", "opt2vla.evaluation.protocol", "schemas.vla")
