"""Sim worker ids are unique in a namespace: sims started side by side (as on two hosts) add workers
instead of serving the same ones in lockstep, and an evaluation spreads over all of them."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tsnav.dataset.episodes import load_split
from tsnav.evaluation.evaluate import RunFolder, evaluate
from tsnav.kernel import protocol
from tsnav.kernel.bus import gather
from tsnav.kernel.config import load
from tsnav.navigator.client import SystemClient
from tsnav.navigator.config import NavConfig
from tsnav.ops.run_system import system_for_run

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def two_sims(bus_system):
    """Two sim services of two workers each, started at the same moment, and the other services."""
    return bus_system(
        [
            ("sim", ["--workers", "2"]),
            ("sim", ["--workers", "2"]),
            ("perception", []),
            ("planner", []),
            ("judge", []),
        ],
        "twosims",
    )


def test_two_sims_started_at_once_take_different_workers(two_sims):
    c = SystemClient(two_sims.session, two_sims.namespace, 30.0)
    try:
        assert c.workers() == [0, 1, 2, 3]
        for w in range(4):  # each worker is served by one sim only: a request is executed once
            owners = gather(two_sims.session, protocol.sim_key(two_sims.namespace, w, "info"), 2.0)
            assert len(owners) == 1, owners
        instances = {
            m["instance"]
            for m in gather(two_sims.session, protocol.every_worker(two_sims.namespace, "info"), 2.0)
        }
        assert len(instances) == 2
    finally:
        c.close()


def test_an_evaluation_spreads_over_every_worker_of_both_sims(two_sims, tmp_path):
    cfg = load(flags={"bus.connect": (two_sims.endpoint,), "bus.namespace": two_sims.namespace}, env={})
    episodes = load_split("val_unseen")[:4]
    run = {"split": "val_unseen", "episodes": [e.episode_id for e in episodes]}
    with system_for_run(cfg, None, lambda _: None) as client:
        assert client.worker_ids == [0, 1, 2, 3]
        folder = RunFolder(tmp_path, run, False)
        stats = evaluate(client, episodes, folder, NavConfig(max_steps=2), workers=client.worker_ids)
    assert stats["episodes"] == 4 and stats["errors"] == 0
    assert len({r["worker"] for r in folder.records.values()}) >= 2  # more than one sim's workers ran


def test_a_first_worker_already_served_is_refused_with_who_serves_it(two_sims):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "tsnav.services.sim",
            "--connect",
            two_sims.endpoint,
            "--set",
            "sim.first_worker=1",
        ],
        env=two_sims.env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "sim worker 1 is served already by sim" in proc.stderr
