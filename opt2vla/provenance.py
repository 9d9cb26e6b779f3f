"""Code versions for artifact digests: a stage's version changes whenever the source it runs changes."""

from __future__ import annotations

import functools
import hashlib
import importlib
from pathlib import Path

from opt2vla import __version__


@functools.cache
def code_version(*packages: str) -> str:
    """``<release>+<hash>``: the hash covers every ``.py`` file of the named packages (sorted, path and bytes)."""
    digest = hashlib.sha256()
    for package in sorted(packages):
        root = Path(importlib.import_module(package).__file__).parent
        for path in sorted(root.rglob("*.py")):
            digest.update(str(path.relative_to(root.parent)).encode())
            digest.update(path.read_bytes())
    return f"{__version__}+{digest.hexdigest()[:12]}"


TO_GENERATION_PACKAGES = ("opt2vla.trajopt", "opt2vla.robot", "opt2vla.skills", "schemas")
FCT_TRAINING_PACKAGES = ("opt2vla.control", "opt2vla.sim", "opt2vla.robot", "opt2vla.skills", "schemas")
