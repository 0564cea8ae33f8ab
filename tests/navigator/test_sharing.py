"""Instances of a stateless service share requests: each request goes to one instance, the least
loaded by this client, and one that leaves a request unanswered is skipped. Real processes, real Zenoh."""

from __future__ import annotations

import os
import signal
import threading
from collections import Counter

import pytest

from tsnav.kernel import protocol
from tsnav.kernel.bus import gather
from tsnav.navigator.client import SystemClient

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def two_perceptions(bus_system):
    return bus_system([("sim", []), ("perception", []), ("perception", [])], "sharing")


@pytest.fixture(scope="module")
def panorama(two_perceptions):
    c = SystemClient(two_perceptions.session, two_perceptions.namespace, 30.0)
    try:
        return c.reset(0, {"scene": 2003})["panorama"]
    finally:
        c.close()


def _instances(system) -> list[str]:
    """The two perception instances' names, asked until both are found: a loaded machine's router may
    answer a liveliness query after its timeout, and an empty answer would fail the test, not the code."""
    names: list[str] = []
    for _ in range(10):
        replies = system.session.liveliness().get(protocol.live_selector(system.namespace), timeout=2.0)
        keys = [str(r.ok.key_expr) for r in replies if r.ok]
        names = sorted(i.instance for i in map(protocol.LiveInfo.parse, keys) if i.service == "perception")
        if len(names) == 2:
            break
    return names


def test_each_instance_serves_its_own_key_alone(two_perceptions):
    key = protocol.service_key(two_perceptions.namespace, "perception", "info")
    a, b = _instances(two_perceptions)
    assert len(gather(two_perceptions.session, key, 3.0)) == 2  # the shared key: every instance
    for name in (a, b):
        replies = gather(two_perceptions.session, protocol.instance_key(key, name), 3.0)
        assert [r["served_by"] for r in replies] == [name]


def test_concurrent_requests_are_spread_over_both_instances(two_perceptions, panorama):
    c = SystemClient(two_perceptions.session, two_perceptions.namespace, 30.0)
    served: Counter = Counter()
    lock = threading.Lock()

    def ask() -> None:
        for _ in range(3):
            reply = c._shared(
                "perception",
                protocol.service_key(two_perceptions.namespace, "perception", "candidates"),
                panorama=panorama,
            )
            with lock:
                served[reply["served_by"]] += 1

    try:
        assert not c.wait_for(["perception"], 10)
        threads = [threading.Thread(target=ask) for _ in range(2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(120)
    finally:
        c.close()
    assert sum(served.values()) == 6
    assert set(served) == set(_instances(two_perceptions)), served  # both worked, each request once


def test_an_instance_that_stops_answering_is_skipped(two_perceptions, panorama):
    c = SystemClient(two_perceptions.session, two_perceptions.namespace, 3.0)  # a short wait: a test
    key = protocol.service_key(two_perceptions.namespace, "perception", "candidates")
    first = _instances(two_perceptions)[0]  # the one a fresh client asks first (fewest in hand, then name)
    frozen = next(p for p in two_perceptions.procs.values() if first.endswith(f"-{p.pid}"))
    os.kill(frozen.pid, signal.SIGSTOP)  # alive to Zenoh for its lease, but answering nothing
    try:
        assert not c.wait_for(["perception"], 10)
        answers = [c._shared("perception", key, panorama=panorama)["served_by"] for _ in range(4)]
        shunned = set(c._shunned)
    finally:
        os.kill(frozen.pid, signal.SIGCONT)
        c.close()
    assert first not in answers and len(set(answers)) == 1  # all from the instance that answers
    assert shunned == {first}  # asked once, then skipped: one wait in all, not one per request


def test_an_instance_on_the_named_host_is_asked_first_while_one_there_is_left(two_perceptions):
    c = SystemClient(two_perceptions.session, two_perceptions.namespace, 3.0)
    try:
        ns = two_perceptions.namespace
        far, near = (
            protocol.LiveInfo(ns, "perception", n, h, 1, "0", 0) for n, h in (("a", "h1"), ("b", "h2"))
        )
        with c._lock:
            c._live["perception"] = {far.key, near.key}
        c._in_hand["a"], c._in_hand["b"] = 0, 3  # the far one is the less loaded
        assert c._pick("perception", [], "h2") == "b"  # the sim's own host first
        assert c._pick("perception", [], None) == "a"  # no host named: by load
        assert c._pick("perception", ["b"], "h2") == "a"  # the near one tried: the others
        assert c._pick("perception", [], "h9") == "a"  # nobody on that host: by load
    finally:
        c.close()
