"""scripts/build_lexicon.py on a tiny WordNet written in WordNet's own database format."""

from __future__ import annotations

import gzip
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "build_lexicon.py"

# offset: (lemmas, pointers [(symbol, offset)], gloss)
SYNSETS = {
    "00000001": (["artifact"], [], "a man-made object"),
    "00000002": (["furniture"], [("@", "00000001")], "furnishings that make a room ready"),
    "00000003": (["appliance"], [("@", "00000001")], "a device for a job in the home"),
    "00000004": (["kitchen_appliance"], [("@", "00000003")], "an appliance used in preparing food"),
    "00000005": (["stove", "range"], [("@", "00000004")], "an appliance for cooking food"),
    "00000006": (["refrigerator", "icebox"], [("@", "00000003")], "white goods for storing food cold"),
    "00000007": (["fridge"], [("@", "00000006")], "an electric refrigerator"),
    "00000008": (["sofa", "couch"], [("@", "00000002")], "an upholstered seat for more than one"),
    "00000009": (["bathtub", "tub"], [("@", "00000001")], "a large open container to wash the body"),
    "00000010": (["room"], [], "an area within a building"),
    "00000011": (["kitchen"], [("@", "00000010")], "a room equipped for preparing meals"),
    "00000012": (["bathroom"], [("@", "00000010"), ("%p", "00000009")], "a room containing a bathtub"),
    "00000013": (["range"], [], "an area in which something acts"),
}
INDEX = {  # lemma: offsets in sense order
    "artifact": ["00000001"],
    "furniture": ["00000002"],
    "appliance": ["00000003"],
    "kitchen_appliance": ["00000004"],
    "stove": ["00000005"],
    "range": ["00000013", "00000005"],
    "refrigerator": ["00000006"],
    "icebox": ["00000006"],
    "fridge": ["00000007"],
    "sofa": ["00000008"],
    "couch": ["00000008"],
    "bathtub": ["00000009"],
    "tub": ["00000009"],
    "room": ["00000010"],
    "kitchen": ["00000011"],
    "bathroom": ["00000012"],
}


def _write_wordnet(folder: Path) -> None:
    lines = ["  1 This is a licence header line, skipped"]
    for off, (lemmas, ptrs, gloss) in SYNSETS.items():
        words = " ".join(f"{lem} 0" for lem in lemmas)
        pointers = " ".join(f"{sym} {target} n 0000" for sym, target in ptrs)
        lines.append(f"{off} 06 n {len(lemmas):02x} {words} {len(ptrs):03d} {pointers} | {gloss}  ")
    (folder / "data.noun").write_text("\n".join(lines) + "\n")
    index = [
        f"{lemma} n {len(offs)} 0 {len(offs)} 0 {' '.join(offs)}  " for lemma, offs in sorted(INDEX.items())
    ]
    (folder / "index.noun").write_text("\n".join(index) + "\n")
    (folder / "index.verb").write_text("range v 1 0 1 0 00000099  \n")  # "range" is a verb too
    (folder / "index.adj").write_text("")
    (folder / "index.adv").write_text("")
    (folder / "LICENSE").write_text("Tiny WordNet licence\n")


def _module():
    spec = importlib.util.spec_from_file_location("build_lexicon", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look themselves up there
    spec.loader.exec_module(module)
    return module


def test_the_lexicon_says_what_wordnet_says(tmp_path: Path) -> None:
    _write_wordnet(tmp_path)
    build = _module()
    scope = build.Scope(
        things=("artifact.n.01",),
        places=("room.n.01",),
        plants=(),
        rooms=("kitchen.n.01", "bathroom.n.01"),
        household=("appliance.n.01", "artifact.n.01"),
    )
    data = build.build(tmp_path, scope)
    phrases, concepts = data["phrases"], data["concepts"]
    assert phrases["couch"] == ["sofa.n.01"]  # synonyms share a sense
    assert phrases["range"] == ["stove.n.01"]  # only the house's senses of a word
    assert concepts["fridge.n.01"]["up"][0] == ["refrigerator.n.01"]  # a kind of refrigerator
    assert concepts["kitchen.n.01"]["kind"] == "room" and concepts["stove.n.01"]["kind"] == "object"
    assert "kitchen_appliance.n.01" in data["rooms"]["kitchen.n.01"]  # a compound of the room's name
    assert "bathtub.n.01" in data["rooms"]["bathroom.n.01"]  # a part, and named by the gloss
    assert "sofa.n.01" not in data["rooms"]["kitchen.n.01"]
    assert "sofa" in data["vocabulary"] and "range" not in data["vocabulary"]  # nouns only
    assert data["licence"] == "Tiny WordNet licence"


def test_everyday_names_go_ahead_of_wordnet_senses_and_join_the_vocabulary(tmp_path: Path) -> None:
    _write_wordnet(tmp_path)
    build = _module()
    (tmp_path / "everyday.toml").write_text(
        '[things]\n"cooker" = ["stove.n.01"]\n"Range" = ["refrigerator.n.01"]\n'
    )
    everyday = build.read_everyday(tmp_path / "everyday.toml")
    scope = build.Scope(things=("artifact.n.01",), places=("room.n.01",), plants=(), rooms=(), household=())
    data = build.build(tmp_path, scope, everyday)
    assert data["phrases"]["cooker"] == ["stove.n.01"]  # a name WordNet lacks
    assert data["phrases"]["range"] == ["refrigerator.n.01", "stove.n.01"]  # ahead of WordNet's own
    assert {"cooker", "range"} <= set(data["vocabulary"]) and data["everyday"] == ["cooker", "range"]


def test_a_bad_everyday_file_is_a_clear_error(tmp_path: Path) -> None:
    _write_wordnet(tmp_path)
    build = _module()
    scope = build.Scope(things=("artifact.n.01",), places=("room.n.01",), plants=(), rooms=(), household=())
    with pytest.raises(SystemExit, match=r"'hob': sofa\.n\.09 not in the lexicon's WordNet scope"):
        build.build(tmp_path, scope, {"hob": ["sofa.n.09"]})
    (tmp_path / "bad.toml").write_text('[things]\n"hob" = "stove.n.01"\n')
    with pytest.raises(SystemExit, match="must be a list of WordNet sense names"):
        build.read_everyday(tmp_path / "bad.toml")
    (tmp_path / "broken.toml").write_text("[things\n")
    with pytest.raises(SystemExit, match=r"broken\.toml"):
        build.read_everyday(tmp_path / "broken.toml")


def test_a_wordnet_without_the_default_scope_is_a_clear_error(tmp_path: Path) -> None:
    _write_wordnet(tmp_path)
    out = tmp_path / "lexicon.json.gz"
    run = subprocess.run(
        [sys.executable, str(SCRIPT), str(tmp_path), "--out", str(out)], capture_output=True, text=True
    )
    assert run.returncode != 0 and "not in this WordNet" in run.stderr and not out.exists()


def test_the_shipped_lexicon_loads_and_carries_the_licence() -> None:
    from importlib import resources

    raw = resources.files("tsnav.services.planner.backends").joinpath("lexicon.json.gz").read_bytes()
    data = json.loads(gzip.decompress(raw))
    assert "Princeton University" in data["licence"] and "WordNet 3.0" in data["source"]
    assert data["phrases"]["refrigerator"] == ["refrigerator.n.01"]
    assert data["phrases"]["lounge"][0] == "living_room.n.01"  # scripts/lexicon_everyday.toml
