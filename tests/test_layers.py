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
SOURCES = {"shared": "tsnav", "services": "tsnav.services"}  # pyproject.toml's package-dir

KERNEL = {
    "tsnav",
    "tsnav.protocol",
    "tsnav.bus",
    "tsnav.serve",
    "tsnav.router",
    "tsnav.config",
    "tsnav.errors",
    "tsnav.descriptions",  # the grammars of the wire's two texts (docs/PROTOCOL.md): a candidate's
    "tsnav.history",  # description and the history lines, written and read in different layers
}
OPS = {"tsnav.launcher", "tsnav.local", "tsnav.run_system", "tsnav.inprocess", "tsnav.tap", "tsnav.secure"}
OPS |= {"tsnav.fabric_bench", "tsnav.llm_bench"}
NAVIGATOR = {"tsnav.metrics"}  # the VLN-CE metrics the evaluation reports

# what each layer may import besides itself; the CLI may import everything
ALLOWED = {
    "kernel": set(),
    "llm": {"kernel"},
    "service": {"kernel", "llm"},  # and its own service's modules: never another service's
    "navigator": {"kernel", "dataset"},  # episodes come as the dataset's Episode
    "dataset": {"kernel", "service:sim"},  # episodes are drawn on the sim's houses, with its geodesics
    "ops": {"kernel", "llm", "service", "dataset", "navigator"},  # they start and compose the rest
}

DEBT = {
    # perception's training and evaluation code renders houses and reads the splits: it belongs in a
    # training package of its own, outside the service
    ("tsnav.services.perception.segmenter", "tsnav.dataset.build"),
    ("tsnav.services.perception.segmenter", "tsnav.services.sim.generator"),
    ("tsnav.services.perception.segmenter", "tsnav.services.sim.navgraph"),
    ("tsnav.services.perception.segmenter", "tsnav.services.sim.world"),
    ("tsnav.services.perception.tagger", "tsnav.dataset.build"),
    ("tsnav.services.perception.tagger", "tsnav.services.sim.generator"),
    ("tsnav.services.perception.tagger", "tsnav.services.sim.navgraph"),
    ("tsnav.services.perception.tagger", "tsnav.services.sim.world"),
    ("tsnav.services.perception.waypoints.evaluate", "tsnav.dataset.build"),
    ("tsnav.services.perception.waypoints.train", "tsnav.dataset.build"),
    ("tsnav.services.perception.waypoints.train", "tsnav.dataset.episodes"),
    ("tsnav.services.perception.waypoints.train", "tsnav.services.sim.generator"),
    ("tsnav.services.perception.waypoints.data", "tsnav.services.sim.generator"),
    ("tsnav.services.perception.waypoints.data", "tsnav.services.sim.navgraph"),
    ("tsnav.services.perception.waypoints.data", "tsnav.services.sim.world"),
    # the describers' label space is the sim's catalogue (categories, room types): a shared vocabulary
    # module would hold it; the candidate views' drawing reuses the sim's top-down helpers
    ("tsnav.services.perception.segmenter", "tsnav.services.sim.catalogue"),
    ("tsnav.services.perception.segmenter", "tsnav.services.sim.house"),
    ("tsnav.services.perception.tagger", "tsnav.services.sim.catalogue"),
    ("tsnav.services.perception.tagger", "tsnav.services.sim.house"),
    ("tsnav.services.perception.views", "tsnav.services.sim.topdown"),
}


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
    """The layer a module belongs to: kernel, llm, service:<name>, navigator, dataset, ops or cli."""
    if module in KERNEL:
        return "kernel"
    if module in OPS:
        return "ops"
    if module in NAVIGATOR:
        return "navigator"
    parts = module.split(".")
    if parts[1] == "services" and len(parts) > 2:
        return f"service:{parts[2]}"
    if parts[1] in ("llm", "navigator", "dataset", "cli"):
        return parts[1]
    if parts[1] == "__main__":
        return "cli"
    raise AssertionError(f"{module} belongs to no layer: add it to one in tests/test_layers.py")


def allowed(importer: str, imported: str) -> bool:
    a, b = layer(importer), layer(imported)
    rules = ALLOWED["service" if a.startswith("service:") else a] if a not in (b, "cli") else {b}
    return b in rules or (b.startswith("service:") and "service" in rules)


def imports(path: Path, module: str, known: dict[str, Path]) -> set[str]:
    """The tsnav modules `path` imports, at module level or inside functions, each resolved to the
    longest known module name (`from tsnav.bus import request` -> tsnav.bus)."""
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
    for module in KERNEL:
        assert {t for t in imports(known[module], module, known) if layer(t) != "kernel"} == set(), module


def test_a_module_outside_every_layer_is_named():
    assert layer("tsnav.services.sim.world") == "service:sim" and layer("tsnav.tap") == "ops"
    try:
        layer("tsnav.newthing")
    except AssertionError as exc:
        assert "tsnav.newthing belongs to no layer" in str(exc)
    else:
        raise AssertionError("an unknown module was given a layer")
