"""The perception service as real processes: found by liveliness, two instances share the requests."""

from __future__ import annotations

import collections
import os
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from tsnav import protocol
from tsnav.bus import RemoteError, open_session, request
from tsnav.config import load


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def two_instances():
    ep = f"tcp/127.0.0.1:{free_port()}"
    ns = f"p{os.getpid()}"
    env = {**os.environ, "TSNAV__BUS__NAMESPACE": ns}
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "tsnav.router", "--listen", ep], env=env, stderr=subprocess.DEVNULL
        )
    ]
    time.sleep(0.3)
    for name in ("one", "two"):
        procs.append(
            subprocess.Popen(
                [sys.executable, "-m", "tsnav.services.perception", "--connect", ep, "--instance", name],
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
    session = open_session(load(flags={"bus.connect": (ep,), "bus.namespace": ns}, env={}).bus)
    try:
        deadline = time.time() + 60
        while len(list(session.liveliness().get(protocol.live_selector(ns), timeout=1.0))) < 2:
            if time.time() > deadline:
                pytest.fail("the perception services did not come up")
            time.sleep(0.2)
        time.sleep(0.5)
        yield session, ns
    finally:
        session.close()
        for p in procs[::-1]:
            p.terminate()
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()


def test_two_instances_share_requests_and_bad_ones_get_errors(two_instances, observation):
    session, ns = two_instances
    key = protocol.service_key(ns, "perception", "candidates")
    served = collections.Counter()
    for _ in range(40):  # Zenoh spreads queries over matching queryables; both show up well within 40
        out = request(session, key, 30, panorama=observation["panorama"])
        served[out["served_by"]] += 1
        assert 1 <= len(out["candidates"]) <= 5
        assert out["candidates"][0]["view"].shape == (224, 224, 3)
        if len(served) == 2 and sum(served.values()) >= 8:
            break
    assert set(served) == {"one", "two"}, served
    bad = dict(observation["panorama"], depth_mm=observation["panorama"]["depth_mm"][:6])
    with pytest.raises(RemoteError, match="6 views") as err:
        request(session, key, 30, panorama=bad)
    assert err.value.code == protocol.MALFORMED
    replies = list(session.get(key, payload=b"nonsense", timeout=10))
    assert protocol.decode(replies[0].ok.payload.to_bytes())["error"]["code"] == protocol.MALFORMED
    # and both keep serving
    again = collections.Counter(
        request(session, key, 30, panorama=observation["panorama"])["served_by"] for _ in range(20)
    )
    assert set(again) == {"one", "two"}, again
    assert np.isfinite([c["distance"] for c in out["candidates"]]).all()
