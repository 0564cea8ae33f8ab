"""The panorama's path over real processes and Zenoh: perception fetches it from the sim, so the
navigator's link carries none; a frame the sim no longer holds is sent along instead; a sim that packs
its arrays (sim.compress) serves the same pixels."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from tsnav.dataset.episodes import find_episode
from tsnav.evaluation.episode import spec_of
from tsnav.kernel import shm
from tsnav.navigator.client import SystemClient, has_pixels

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def system(bus_system):
    # worker 0 packs its arrays; worker 1 (a second sim) sends them raw
    return bus_system(
        [
            ("sim", ["--set", "sim.compress=true", "--set", "sim.first_worker=0"]),
            ("sim", ["--set", "sim.first_worker=1"]),
            ("perception", []),
        ],
        "datapath",
    )


@pytest.fixture
def client(system):
    c = SystemClient(system.session, system.namespace, 30.0)
    assert not c.wait_for(["sim", "perception"], 20)
    c.segmentation = False  # as the navigator asks with a pixels-only describer
    yield c
    c.close()


def _episode() -> dict:
    return spec_of(find_episode("val_seen:0")).reset_map()


def _without_views(cands: list[dict]) -> list[dict]:
    return [{k: v for k, v in c.items() if k not in ("view", "view_jpeg")} for c in cands]


@pytest.mark.parametrize("worker", [0, 1])
def test_fetched_panoramas_give_the_candidates_a_carried_one_does_in_a_fraction_of_the_bytes(client, worker):
    moved: list[int] = []
    client.meter = lambda sent, received: moved.append(sent + received)
    carried = client.reset(worker, _episode())
    assert has_pixels(carried["panorama"])
    by_hand = client.candidates(carried["panorama"], views=False)
    carried_bytes, moved[:] = sum(moved), []
    client.perception_fetches = True
    lean = client.reset(worker, _episode())
    assert not has_pixels(lean["panorama"]) and lean["pose"] == carried["pose"]
    fetched = client.candidates(lean["panorama"], views=False)
    assert _without_views(fetched) == _without_views(by_hand)
    assert sum(moved) < carried_bytes / 50  # 4 MB each way carried; a few kB named
    moved[:] = []
    full = client.pixels(lean["panorama"])  # what a run that keeps its views fetches itself
    if shm.HOST is not None:  # from this host, packed or not: a pointer into the sim's shared memory
        assert sum(moved) < 8_000
    assert np.array_equal(full["rgb"], client.pixels(carried["panorama"])["rgb"])


def test_a_sim_that_packs_its_arrays_sends_a_quarter_of_the_bytes_for_the_same_pixels(client):
    sizes, pixels = [], []
    for worker in (0, 1):
        moved: list[int] = []
        client.meter = lambda sent, received, moved=moved: moved.append(received)
        pixels.append(client.reset(worker, _episode())["panorama"])
        sizes.append(sum(moved))
    assert sizes[0] < sizes[1] / 4  # zstd, lossless
    for name in ("rgb", "depth_mm"):
        assert np.array_equal(pixels[0][name], pixels[1][name])


def test_a_frame_the_sim_no_longer_holds_is_rendered_again_and_sent_along(client, caplog):
    client.perception_fetches = True
    lean = client.reset(0, _episode())
    expected = client.candidates(lean["panorama"], views=False)
    gone = {**lean["panorama"], "frame": lean["panorama"]["frame"] - 10}
    with caplog.at_level(logging.WARNING, "tsnav.navigator"):
        again = client.candidates(gone, views=False)
    assert _without_views(again) == _without_views(expected)
    assert "no longer holds panorama frame" in caplog.text
    assert not client._fetch_refused  # a lost frame is no reason to stop fetching
    assert client.pixels(gone)["frame"] > lean["panorama"]["frame"]  # rendered anew where it stands
