"""scripts/describer_agreement.py: its scores on hand-made descriptions, and one real house end to end."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import pytest

from tsnav.services.perception.describe import SeenObject
from tsnav.services.perception.segmenter import ObjectGroup

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "describer_agreement.py"


@pytest.fixture(scope="module")
def script():
    spec = importlib.util.spec_from_file_location("describer_agreement", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _seen(*names: str) -> list[SeenObject]:
    return [SeenObject(k, n, 0.0, 2.0) for k, n in enumerate(names)]


def test_scores_on_hand_made_descriptions(script):
    pairs = [
        # the same room, a doorway the segmenter missed, one object of two found (colour aside)
        (
            ("", _seen("white refrigerator", "brown table"), "kitchen", "hallway"),
            ("", _seen("refrigerator"), "kitchen", None),
        ),
        # a wrong room, a doorway named where there is none, one object right and one extra
        (("", _seen("red sofa"), "living room", None), ("", _seen("grey sofa", "bed"), "bedroom", "bedroom")),
    ]
    s = script.agreement(pairs)
    assert s["directions"] == 2 and s["here_room"] == 0.5 and s["leads_into"] == 0.0
    assert s["doorway_recall"] == 0.0 and s["doorway_precision"] == 0.0
    assert s["object_recall"] == pytest.approx(2 / 3) and s["object_precision"] == pytest.approx(2 / 3)
    assert s["object_f1"] == pytest.approx(2 / 3)
    assert s["near_object_recall"] == pytest.approx(2 / 3) and s["near_object_precision"] == pytest.approx(
        2 / 3
    )
    far = [(("", [SeenObject(0, "bed", 0.0, 5.0)], None, None), ("", _seen("bed", "sofa"), None, None))]
    s = script.agreement(far)  # a bed 5 m off is no counterpart of one named 2 m off; a far one is not near
    assert s["near_object_precision"] == 0.0 and s["near_object_recall"] == 0.0 and s["object_recall"] == 1.0
    assert script.category("navy bath mat") == "bath mat" and script.category("bed") == "bed"


def test_near_groups_are_scored_against_the_reference(script):
    ref = [SeenObject(0, "brown sofa", 0.0, 1.5), SeenObject(1, "lamp", 0.0, 4.0)]
    groups = [
        ObjectGroup("grey sofa", 300, 0.9, 0.0, 1.6),  # real: a sofa 1.5 m off, measured 0.1 m further
        ObjectGroup("armchair", 40, 0.45, 0.0, 1.5),  # a phantom: no armchair anywhere near
        ObjectGroup("lamp", 20, 0.5, 0.0, 3.8),  # not near; its distance 0.2 m short
    ]
    r = script.near_report([(groups, ref)])
    assert r["near_groups"] == 2 and r["near_phantom_share"] == 0.5
    assert r["near_confidence_auc"] == 1.0  # the real one is the surer
    assert r["near_phantoms_below_0.6"] == 1.0 and r["near_real_below_0.6"] == 0.0
    assert r["distance_error_median"] == pytest.approx(0.15) and r["distance_bias_median"] == pytest.approx(
        -0.05
    )
    assert script._auc([0.5, 0.9], [0.5]) == 0.75  # a tie counts half


def test_view_centres_are_evenly_spaced_from_ahead(script):
    h = script.view_centres(12)
    assert len(h) == 12 and h[0] == 0.0 and h[3] == pytest.approx(math.pi / 2)
    assert all(-math.pi <= x <= math.pi for x in h)


def test_one_house_end_to_end(script, capsys):
    assert script.main(["--houses", "1036", "--per-house", "1", "--near"]) == 0
    out = capsys.readouterr().out
    assert "directions         12" in out and "object_f1" in out and "near_object_precision" in out
    assert "near_phantom_share" in out and "distance_error_median" in out
