"""The perception service as real processes: found by liveliness, two instances both answer."""

from __future__ import annotations

import numpy as np
import pytest
import zenoh

from tsnav.kernel import protocol
from tsnav.kernel.bus import RemoteError, request


@pytest.fixture(scope="module")
def two_instances(bus_system):
    system = bus_system([("perception", ["--instance", "one"]), ("perception", ["--instance", "two"])], "p")
    return system.session, system.namespace


def answers_of_all(session, key: str, **fields) -> dict[str, dict]:
    """Every instance's answer to one request, by instance (a plain request takes only the first)."""
    payload = protocol.encode({"id": protocol.new_request_id(), "deadline_s": 30.0, **fields})
    replies = session.get(
        key,
        payload=payload,
        timeout=30,
        target=zenoh.QueryTarget.ALL,
        consolidation=zenoh.ConsolidationMode.NONE,
    )
    answers = [protocol.decode(r.ok.payload.to_bytes()) for r in replies if r.ok is not None]
    return {a.get("served_by", "?"): a for a in answers}


def test_both_instances_answer_and_bad_requests_get_errors(two_instances, observation):
    session, ns = two_instances
    key = protocol.service_key(ns, "perception", "candidates")
    out = request(session, key, 30, panorama=observation["panorama"])  # the first answer wins
    assert out["served_by"] in {"one", "two"}
    assert 1 <= len(out["candidates"]) <= 5
    assert out["candidates"][0]["view"].shape == (224, 224, 3)
    assert np.isfinite([c["distance"] for c in out["candidates"]]).all()
    # each instance receives the request and answers it the same way
    both = answers_of_all(session, key, panorama=observation["panorama"])
    assert set(both) == {"one", "two"}, set(both)
    assert [c["heading"] for c in both["one"]["candidates"]] == [
        c["heading"] for c in both["two"]["candidates"]
    ]
    bad = dict(observation["panorama"], depth_mm=observation["panorama"]["depth_mm"][:6])
    with pytest.raises(RemoteError, match="6 views") as err:
        request(session, key, 30, panorama=bad)
    assert err.value.code == protocol.MALFORMED
    replies = list(session.get(key, payload=b"nonsense", timeout=10))
    assert protocol.decode(replies[0].ok.payload.to_bytes())["error"]["code"] == protocol.MALFORMED
    # and both keep serving
    again = answers_of_all(session, key, panorama=observation["panorama"])
    assert set(again) == {"one", "two"} and all(a["ok"] for a in again.values())
