"""The import graph runs one way: no package imports from a layer above its own (the science package ``opt2vla``,
then ``storage``, ``tasks``, ``flows`` and, on top, the command line ``cli``), so ``opt2vla`` imports no Prefect,
``flows``, ``tasks`` or ``cli``."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAYERS: list[set[str]] = [
    {"schemas"},
    {"opt2vla", "opt2vla._gl", "opt2vla.friction", "opt2vla.geometry", "opt2vla.progress", "opt2vla.provenance",
     "opt2vla.robot"},
    {"opt2vla.skills"},
    {"opt2vla.sim"},
    {"opt2vla.trajopt", "opt2vla.control", "opt2vla.dataset"},
    {"opt2vla.rollouts", "opt2vla.vla"},
    {"opt2vla.evaluation"},
    {"storage", "opt2vla.report"},
    {"prefect", "tasks"},
    {"flows"},
    {"cli"},
]
"""Bottom to top. ``opt2vla.report`` reads artifacts from the store; the CLI sits on everything."""
PACKAGES = ("schemas", "opt2vla", "storage", "tasks", "flows", "cli")


def _part(module: str) -> str:
    """The layer entry of a module: ``opt2vla.<package or top-level module>``, else its top-level name."""
    parts = module.removesuffix(".__init__").split(".")
    return ".".join(parts[:2]) if parts[0] == "opt2vla" and len(parts) > 1 else parts[0]


def _layer(part: str) -> int | None:
    return next((i for i, layer in enumerate(LAYERS) if part in layer), None)


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def test_no_import_runs_back_up_a_layer() -> None:
    upward = []
    for path in sorted(p for package in PACKAGES for p in (ROOT / package).rglob("*.py")):
        source = _part(".".join(path.relative_to(ROOT).with_suffix("").parts))
        own = _layer(source)
        assert own is not None, f"{path.relative_to(ROOT)}: {source} is in no layer of {__file__}"
        for name in sorted(_imports(path)):
            layer = _layer(_part(name))
            if layer is not None and layer > own:
                upward.append(f"{path.relative_to(ROOT)} imports {name}")
    assert upward == []


def test_the_science_package_imports_no_prefect_flows_tasks_or_cli() -> None:
    offenders = [f"{path.relative_to(ROOT)} imports {name}" for path in sorted((ROOT / "opt2vla").rglob("*.py"))
                 for name in sorted(_imports(path)) if _part(name) in {"prefect", "flows", "tasks", "cli"}]
    assert offenders == []
