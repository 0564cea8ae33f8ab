"""The dashboard's web routes over a Board (Starlette's TestClient, no server), the page's embedding of
its settings and data, and the `[dashboard]` settings' checks."""

from __future__ import annotations

import json
import math
import re
import threading

import cv2
import numpy as np
import pytest
from starlette.testclient import TestClient

from tsnav.kernel import protocol
from tsnav.kernel.config import ConfigError, load
from tsnav.services.dashboard.app import make_app
from tsnav.services.dashboard.core import Board
from tsnav.services.dashboard.page import render

SCRIPT_END = re.compile(r"</script", re.IGNORECASE)
ATTACK = "</script><script>alert(1)</script><!-- "


def embedded(html: str, element: str):
    m = re.search(rf'<script id="{element}" type="application/json">(.*?)</script>', html, re.S)
    assert m is not None, f"no {element} script in the page"
    return json.loads(m.group(1))


def start(eid: str, instruction: str = "go", scene=1000) -> bytes:
    return protocol.encode(
        {
            "type": "start",
            "episode_id": eid,
            "t": 1.0,
            "scene": scene,
            "instruction": instruction,
            "pose": {"x": 1.0, "y": 1.0, "heading": 0.0},
            "worker": 0,
        }
    )


def panorama(eid: str) -> bytes:
    rgb = np.random.default_rng(0).integers(0, 256, (12, 64, 64, 3), dtype=np.uint8)
    return protocol.encode({"episode_id": eid, "pose": {"x": 1.0, "y": 1.0, "heading": 0.0}, "rgb": rgb})


@pytest.fixture
def dash():
    board = Board("lab")
    stopping = threading.Event()
    client = TestClient(make_app(board, 50.0, stopping), raise_server_exceptions=False)
    yield board, client, stopping
    stopping.set()
    client.close()


def test_the_page_is_html_with_its_settings_embedded(dash):
    _, client, _ = dash
    r = client.get("/")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    assert r.headers["cache-control"] == "no-store"
    settings = embedded(r.text, "settings")
    assert settings["mode"] == "live" and settings["title"] == "tsnav dashboard: lab"
    assert settings["frame"] == "frame/{episode}.jpg?n={picture}" and settings["map"] == "map/{scene}.png"
    assert embedded(r.text, "data") is None  # a live page gets its data from /stream
    assert "/*SCRIPT*/" not in r.text and "/*STYLE*/" not in r.text and "EventSource" in r.text


def test_an_episode_id_or_instruction_holding_script_end_tags_cannot_close_the_script():
    template = render({"mode": "static"})
    settings = {"mode": "static", "title": f"run {ATTACK}"}
    data = {"episodes": [{"episode_id": f"ep{ATTACK}", "steps": [{"instruction": ATTACK.upper()}]}]}
    html = render(settings, data)
    assert len(SCRIPT_END.findall(html)) == len(SCRIPT_END.findall(template)) == 3
    assert embedded(html, "settings") == settings and embedded(html, "data") == data


def test_an_instruction_cannot_put_the_script_in_its_double_escaped_state():
    html = render({"mode": "static"}, {"episodes": [{"instruction": "<!--<script>"}]})
    data_script = html.split('<script id="data" type="application/json">', 1)[1].split("</script>", 1)[0]
    assert "<!--" not in data_script and "<script" not in data_script.lower()


def test_state_is_the_whole_board_as_json(dash):
    board, client, _ = dash
    board.on_event("k", start("a", instruction=ATTACK))
    r = client.get("/state")
    assert r.status_code == 200 and r.headers["content-type"] == "application/json"
    state = r.json()
    assert state["namespace"] == "lab" and [e["episode_id"] for e in state["listing"]] == ["a"]
    assert state["episodes"]["a"]["instruction"] == ATTACK and state["episodes"]["a"]["path"] == [
        [1.0, 1.0, 0]
    ]
    assert state["progress"] is None and state["health"] == [] and state["maps"] == {}


def test_a_nan_in_an_event_does_not_break_the_state(dash):
    board, client, _ = dash
    board.on_event("k", start("a"))
    board.on_event(
        "k",
        protocol.encode(
            {"type": "decision", "episode_id": "a", "t": 2.0, "sub_goal": 0, "distance_m": math.nan}
        ),
    )
    assert client.get("/state").status_code == 200


def test_a_frame_is_404_until_drawn_then_a_jpeg(dash):
    board, client, _ = dash
    board.on_event("k", start("a"))
    r = client.get("/frame/a.jpg")
    assert r.status_code == 404 and r.headers["content-type"].startswith("text/plain")
    board.draw(panorama("a"))
    r = client.get("/frame/a.jpg?n=1")
    assert r.status_code == 200 and r.headers["content-type"] == "image/jpeg"
    assert r.content == board.frame("a")
    assert cv2.imdecode(np.frombuffer(r.content, np.uint8), cv2.IMREAD_COLOR) is not None
    assert client.get("/frame/b.jpg").status_code == 404


def test_a_map_is_served_once_drawn(dash):
    board, client, _ = dash
    board.on_event("k", start("a", scene=1000))
    assert client.get("/map/1000.png").status_code == 404
    board.draw_maps()
    r = client.get("/map/1000.png")
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    assert r.content.startswith(b"\x89PNG\r\n\x1a\n")
    assert client.get("/map/2000.png").status_code == 404  # no episode named it


def test_the_stream_begins_with_the_whole_state(dash):
    board, client, stopping = dash
    board.on_event("k", start("a"))
    with client.stream("GET", "/stream") as r:
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/event-stream")
        first = next(r.iter_text())
        stopping.set()
    head, _, rest = first.partition("\n")
    assert head == "event: state" and rest.startswith("data: ") and rest.endswith("\n\n")
    state = json.loads(rest.removeprefix("data: "))
    assert set(state["episodes"]) == {"a"} and state["namespace"] == "lab"


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("dashboard.port=70000", "dashboard.port"),
        ("dashboard.port=-1", "dashboard.port"),
        ("dashboard.push_hz=0", "dashboard.push_hz"),
        ("dashboard.frame_hz=-2", "dashboard.frame_hz"),
        ("dashboard.max_episodes=0", "dashboard.max_episodes"),
    ],
)
def test_a_dashboard_setting_that_cannot_be_used_is_a_config_error_naming_it(override, key):
    with pytest.raises(ConfigError, match=re.escape(key)):
        load(overrides=[override])


def test_the_dashboard_settings_load():
    cfg = load(overrides=["dashboard.port=0", "dashboard.max_episodes=1"]).dashboard
    assert (cfg.port, cfg.max_episodes, cfg.host) == (0, 1, "127.0.0.1")
