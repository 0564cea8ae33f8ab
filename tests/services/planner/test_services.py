"""Planner and judge as real processes over a real router: the three stages end to end with `rules`."""

from __future__ import annotations

import pytest

from tsnav.kernel import protocol
from tsnav.kernel.bus import RemoteError, request


@pytest.fixture(scope="module")
def system(bus_system):
    started = bus_system([("planner", []), ("judge", [])], "pl")
    return started.session, started.namespace


def test_three_stages_over_zenoh(system):
    s, ns = system
    plan = request(
        s,
        protocol.service_key(ns, "planner", "forward"),
        30,
        instruction="Walk out of the bedroom and turn left. Stop next to the fridge.",
    )
    subs = plan["sub_instructions"]
    assert len(subs) >= 2 and plan["call"]["backend"] == "rules" and not plan["call"]["fallback"]
    cands = [
        {
            "index": 0,
            "heading": -1.5,
            "heading_word": "left",
            "distance": 2.0,
            "description": "a doorway into a hallway",
            "room": "bedroom",
            "leads_to": "hallway",
            "objects": [],
        },
        {
            "index": 1,
            "heading": 0.2,
            "heading_word": "ahead",
            "distance": 1.2,
            "description": "a white refrigerator 2.6 m ahead",
            "room": "kitchen",
            "objects": [{"name": "white refrigerator", "heading": 0.2, "distance": 2.6}],
        },
    ]
    now = request(
        s,
        protocol.service_key(ns, "planner", "now"),
        30,
        sub_instruction=subs[-1]["text"],
        landmarks=subs[-1]["landmarks"],
        candidates=cands,
        history=[],
    )
    assert now["choice"] == 1 and now["complete"] is True and now["distance_m"] < 1.5
    verdict = request(
        s,
        protocol.service_key(ns, "judge", "backward"),
        30,
        finished=[x["text"] for x in subs[:-1]],
        current=subs[-1]["text"],
        current_landmarks=subs[-1]["landmarks"],
        replay=[
            {
                "seen": "a white refrigerator 0.6 m ahead",
                "room": "kitchen",
                "distance_m": 1.2,
                "turn_deg": 10.0,
                "objects": ["white refrigerator"],
            }
        ],
    )
    assert verdict["decision"] == "continue" and 0 <= verdict["confidence"] <= 10
    with pytest.raises(RemoteError, match="no candidates"):
        request(s, protocol.service_key(ns, "planner", "now"), 30, sub_instruction="Go.", candidates=[])
    assert request(s, protocol.service_key(ns, "planner", "forward"), 30, instruction="Turn left.")[
        "sub_instructions"
    ]
