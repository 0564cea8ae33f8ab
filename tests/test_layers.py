"""Dependencies point one way: every import inside tsnav, between its layers, is checked against the
rules of docs/ARCHITECTURE.md ("Layers").

The imports that break the rules today are listed in DEBT, each group with why it is there; the test
fails on a new one (put the code where the rules allow, or argue the rule in ARCHITECTURE.md) and on a
listed one that is gone (take it off the list, so that the list only shrinks).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = {"shared/tsnav": "tsnav", "services": "tsnav.services"}  # pyproject.toml's package-dir

# a module's layer is its home: the package right under tsnav (each service is a layer of its own)
LAYERS = ("kernel", "world", "llm", "navigator", "dataset", "evaluation", "training", "ops", "bench", "cli")
BELOW_OPS = {"kernel", "world", "llm", "service", "dataset", "navigator", "evaluation"}
# what each layer may import besides itself; the CLI may import everything
ALLOWED = {
    "kernel": set(),
    "world": {"kernel"},
    "llm": {"kernel"},
    "service": {"kernel", "llm", "world"},  # and its own service's modules: never another service's
    "navigator": {"kernel"},
    "dataset": {"kernel", "world", "service:sim"},  # episodes are drawn with the sim's geodesics
    # episodes come as the dataset's Episode; run folders keep the views as the world's strip pictures
    "evaluation": {"kernel", "world", "navigator", "dataset"},
    "training": BELOW_OPS,  # it renders houses with the sim, reads the splits, writes perception's weights
    "ops": BELOW_OPS,  # they start and compose the rest
    "bench": BELOW_OPS | {"ops"},
}

DEBT: set[tuple[str, str]] = set()  # none left: add one only with its reason, and a plan to remove it


def modules() -> dict[str, Path]:
    """Every module of the package, by import name, from the source folders."""
    found = {}
    for folder, package in SOURCES.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            parts = list(path.relative_to(ROOT / folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join([package, *parts])] = path
    return found


def layer(module: str) -> str:
    """The layer a module belongs to: its home under tsnav, or service:<name> for a service's modules."""
    parts = module.split(".")
    if module in ("tsnav", "tsnav.services"):  # the packages' roots hold only a version and a docstring
        return "kernel"
    if parts[1] == "__main__":
        return "cli"
    if parts[1] == "services" and len(parts) > 2:
        return f"service:{parts[2]}"
    if parts[1] in LAYERS:
        return parts[1]
    raise AssertionError(f"{module} belongs to no layer: add it to one in tests/test_layers.py")


def allowed(importer: str, imported: str) -> bool:
    a, b = layer(importer), layer(imported)
    rules = ALLOWED["service" if a.startswith("service:") else a] if a not in (b, "cli") else {b}
    return b in rules or (b.startswith("service:") and "service" in rules)


def imports(path: Path, module: str, known: dict[str, Path]) -> set[str]:
    """The tsnav modules `path` imports, at module level or inside functions, each resolved to the
    longest known module name (`from tsnav.kernel.bus import request` -> tsnav.kernel.bus)."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            names |= {f"{base}.{a.name}" for a in node.names} | {base}
    out = set()
    for name in names:
        while name not in known and "." in name:
            name = name.rpartition(".")[0]
        if name in known and name != module:
            out.add(name)
    return out


def test_every_import_between_layers_follows_the_rules_or_is_listed_debt():
    known = modules()
    against = {(m, t) for m, path in known.items() for t in imports(path, m, known) if not allowed(m, t)}
    new = sorted(against - DEBT)
    gone = sorted(DEBT - against)
    assert not new, "imports against the layers of docs/ARCHITECTURE.md:\n" + "\n".join(
        f"  {m} -> {t} ({layer(m)} -> {layer(t)})" for m, t in new
    )
    assert not gone, "no longer imported: take these off DEBT in tests/test_layers.py:\n" + "\n".join(
        f"  {m} -> {t}" for m, t in gone
    )


def test_the_kernel_imports_no_layer_above_it():
    known = modules()
    kernel = [m for m in known if layer(m) == "kernel"]
    assert kernel  # the layer map still finds the kernel
    for module in kernel:
        assert {t for t in imports(known[module], module, known) if layer(t) != "kernel"} == set(), module


def test_a_module_outside_every_layer_is_named():
    assert layer("tsnav.services.sim.world") == "service:sim" and layer("tsnav.ops.tap") == "ops"
    try:
        layer("tsnav.newthing")
    except AssertionError as exc:
        assert "tsnav.newthing belongs to no layer" in str(exc)
    else:
        raise AssertionError("an unknown module was given a layer")
