"""The reasoner knows only what an MLLM would: nothing it imports reaches the dataset generator.

Walks the import graph from the rules reasoner's modules (look forward, look now, the judge's audit) and the
planner and judge services, following every ``import`` inside tsnav (at module level or in a function), and
fails on any path into ``tsnav.dataset`` — whose speaker writes the instructions the reasoner is scored on.
"""

from __future__ import annotations

import ast
import importlib.util
import pkgutil
from pathlib import Path

import pytest

import tsnav.services.planner.backends as backends

ROOTS = [
    *(f"{backends.__name__}.{m.name}" for m in pkgutil.iter_modules(backends.__path__)),
    "tsnav.services.planner.core",
    "tsnav.services.planner.service",
    "tsnav.services.judge.core",
    "tsnav.services.judge.service",
]
FORBIDDEN = "tsnav.dataset"


def _source(module: str) -> Path | None:
    spec = importlib.util.find_spec(module)
    return Path(spec.origin) if spec and spec.origin and spec.origin.endswith(".py") else None


def _imports(module: str) -> set[str]:
    path = _source(module)
    if path is None:
        return set()
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            out.add(base)
            out |= {f"{base}.{a.name}" for a in node.names if importlib.util.find_spec(base) is not None}
    return {m for m in out if m.startswith("tsnav") and _resolves(m)}


def _resolves(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def _path_to_forbidden(root: str) -> list[str] | None:
    seen, todo = {root: [root]}, [root]
    while todo:
        module = todo.pop()
        for dep in _imports(module):
            if dep == FORBIDDEN or dep.startswith(FORBIDDEN + "."):
                return [*seen[module], dep]
            if dep not in seen:
                seen[dep] = [*seen[module], dep]
                todo.append(dep)
    return None


@pytest.mark.parametrize("root", ROOTS)
def test_the_reasoner_never_reaches_the_dataset_generator(root: str) -> None:
    path = _path_to_forbidden(root)
    assert path is None, "the reasoner imports the dataset generator: " + " -> ".join(path or [])


def test_the_check_sees_an_import_of_the_generator() -> None:
    # the walk must be able to fail: the dataset's own build module imports the speaker
    assert _path_to_forbidden("tsnav.cli.dataset") is not None
