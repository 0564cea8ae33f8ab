"""The perception service as real processes: found by liveliness, two instances share the requests."""

from __future__ import annotations

import collections

import numpy as np
import pytest

from tsnav import protocol
from tsnav.bus import RemoteError, request


@pytest.fixture(scope="module")
def two_instances(bus_system):
    system = bus_system([("perception", ["--instance", "one"]), ("perception", ["--instance", "two"])], "p")
    return system.session, system.namespace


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
