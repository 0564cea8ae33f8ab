"""A stateless service's inbox over a real Zenoh router: N requests served at once, a full inbox answered
`busy` at once, and a request whose client has already given up dropped unserved."""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from tsnav.kernel import protocol
from tsnav.kernel.bus import Expired, NoReply, QueuedService, RemoteError, deadline_of, open_session, request
from tsnav.kernel.config import load
from tsnav.ops import local


class SlowService(QueuedService):
    """A test double: each request holds a worker for `hold` seconds and counts what it served.

    With several workers, a request first waits (up to 5 s) for a second one to be in service, so
    serving at once is observed however loaded the machine is, and is missed only if it never happens.
    """

    name = "slow"
    hold = 0.6

    def __init__(self, cfg, workers: int, inbox: int):
        super().__init__(cfg, "slow-1")
        self.workers, self.inbox = workers, inbox
        self.served: list[str] = []
        self.active = self.peak = 0
        self.lock = threading.Lock()
        self.together = threading.Event()
        self.release: threading.Event | None = None  # when set by a test: hold each request until it fires

    def concurrency(self) -> int:
        return self.workers

    def inbox_size(self) -> int:
        return self.inbox

    def routes(self, session):
        def work(msg, deadline):
            with self.lock:
                self.active += 1
                self.peak = max(self.peak, self.active)
                if self.active >= 2:
                    self.together.set()
            if self.release is not None:
                self.release.wait(30.0)
            else:
                if self.workers > 1:
                    self.together.wait(5.0)
                time.sleep(self.hold)
            with self.lock:
                self.active -= 1
                self.served.append(msg["tag"])
            return {
                "tag": msg["tag"],
                "deadline_left": None if deadline is None else deadline - time.monotonic(),
            }

        return {protocol.service_key(self.cfg.bus.namespace, "slow", "work"): work}


@pytest.fixture
def bus():
    system = local.start([], "bus")
    cfg = load(flags={"bus.connect": (system.endpoint,), "bus.namespace": system.namespace}, env={})
    session = open_session(cfg.bus)
    yield cfg, session, protocol.service_key(system.namespace, "slow", "work")
    session.close()
    local.stop(system)


def serve(cfg, workers: int, inbox: int) -> SlowService:
    service = SlowService(cfg, workers, inbox)
    service.session = open_session(cfg.bus)
    service.start(service.session)
    time.sleep(0.5)  # the queryable's declaration reaches the router
    return service


def stop(service: SlowService) -> None:
    service.stopping.set()
    service.stop()
    service.session.close()


def test_two_workers_serve_two_at_once_and_a_full_inbox_is_busy(bus):
    cfg, session, key = bus
    service = serve(cfg, workers=2, inbox=1)
    service.release = threading.Event()  # the workers hold their requests until the rest are answered
    try:

        def ask(tag: str):
            try:
                return request(session, key, 40, tag=tag)["tag"]
            except RemoteError as exc:
                return exc.code

        with ThreadPoolExecutor(5) as pool:
            futures = [pool.submit(ask, f"r{k}") for k in range(5)]
            # however slowly the five arrive, two are in service and one in the inbox until released:
            # the other two are answered busy without waiting
            deadline = time.monotonic() + 30
            while sum(f.done() for f in futures) < 2 and time.monotonic() < deadline:
                time.sleep(0.02)
            service.release.set()
            answers = [f.result() for f in futures]
        assert service.peak == 2 and answers.count("busy") == 2
        assert sorted(a for a in answers if a != "busy") == sorted(service.served)
        assert len(service.served) == 3
    finally:
        stop(service)


def test_a_request_whose_client_gave_up_is_not_served(bus):
    cfg, session, key = bus
    service = serve(cfg, workers=1, inbox=4)
    try:
        first = threading.Thread(target=lambda: request(session, key, 10, tag="first"))
        first.start()
        time.sleep(0.1)  # "first" holds the only worker
        with pytest.raises(NoReply):
            request(session, key, 0.3, tag="impatient")  # waits in the inbox past its deadline
        first.join()
        time.sleep(SlowService.hold + 0.3)
        assert service.served == ["first"]  # the impatient one was dropped unserved
    finally:
        stop(service)


def test_deadlines_leave_a_margin_to_reply_and_expire():
    now = time.monotonic()
    assert deadline_of({}, now) is None and deadline_of({"deadline_s": "soon"}, now) is None
    assert deadline_of({"deadline_s": 10.0}, now) == pytest.approx(now + 8.0)  # 2 s to send the reply
    assert deadline_of({"deadline_s": 1.0}, now) == pytest.approx(now + 0.5)
    with pytest.raises(Expired, match="stopped waiting"):
        deadline_of({"deadline_s": 1.0}, now - 2.0)


def test_a_handler_bug_is_logged_once_with_a_short_traceback(caplog):
    from tsnav.kernel import bus

    def deep(n: int) -> None:
        if n == 0:
            raise RecursionError("maximum recursion depth exceeded")
        deep(n - 1)

    key = f"tsnav/t{time.time_ns()}/planner/now"
    with caplog.at_level("ERROR", logger="tsnav.kernel.bus"):
        for _ in range(3):
            try:
                deep(300)
            except RecursionError as exc:
                bus._log_internal(key, exc)
    first, *later = [r.getMessage() for r in caplog.records]
    assert "RecursionError" in first and first.count("\n") < 30  # not 300 frames
    assert len(later) == 2 and all("\n" not in m and "failed again" in m for m in later)


def test_a_hung_second_instance_does_not_stall_the_answer_of_the_first(tmp_path):
    with local.running([], "hung") as system:
        cfg = load(flags={"bus.connect": (system.endpoint,)}, env={})
        key = f"tsnav/{system.namespace}/planner/now"
        answered, released = threading.Event(), threading.Event()
        held = []

        def fast(query):
            query.reply(query.key_expr, protocol.reply(None, choice=1))

        def hung(query):  # holds the query (a wedged handler) until the client has its answer, or 60 s
            held.append(query)

            def later():
                answered.wait(60)
                released.set()
                held.clear()

            threading.Thread(target=later, daemon=True).start()

        with open_session(cfg.bus) as a, open_session(cfg.bus) as b, open_session(cfg.bus) as c:
            qa = a.declare_queryable(key, fast)
            qb = b.declare_queryable(key, hung)
            time.sleep(0.5)  # the declarations reach the client's session
            reply = request(c, key, 120.0)
            returned_first = not released.is_set()
            answered.set()
            qa.undeclare()
            qb.undeclare()
    assert reply["choice"] == 1 and returned_first, "the answer waited for the hung instance"


WEDGED = r"""
import sys, threading
from tsnav.kernel import protocol
from tsnav.kernel.bus import QueuedService
from tsnav.kernel.config import load

class Stuck(QueuedService):
    name = "stuck"

    def routes(self, session):
        key = protocol.service_key(self.cfg.bus.namespace, "stuck", "work")
        return {key: lambda msg, deadline: threading.Event().wait()}  # never answers

endpoint, ns = sys.argv[1], sys.argv[2]
cfg = load(None, [f'bus.connect=["{endpoint}"]', f"bus.namespace={ns}", "bus.wedged_after_s=1"], env={})
sys.exit(Stuck(cfg, "stuck-1").run())
"""


def test_a_service_whose_handler_is_stuck_past_its_deadline_exits_to_be_restarted(bus):
    import subprocess
    import sys

    from tsnav.kernel.bus import WEDGED_EXIT
    from tsnav.navigator.client import SystemClient

    cfg, session, _ = bus
    ns = cfg.bus.namespace
    proc = subprocess.Popen(
        [sys.executable, "-c", WEDGED, cfg.bus.connect[0], ns], stderr=subprocess.PIPE, text=True
    )
    try:
        client = SystemClient(session, ns, 5.0)
        assert not client.wait_for(["stuck"], 30)  # its token is up: alive as far as liveliness knows
        with pytest.raises(NoReply):
            request(session, protocol.service_key(ns, "stuck", "work"), 1.0)
        _, err = proc.communicate(timeout=30)
        client.close()
    finally:
        proc.kill()
    assert proc.returncode == WEDGED_EXIT
    assert "stuck stuck-1 is wedged: a handler of" in err and "after its client gave up" in err


def test_a_request_may_carry_fields_named_like_the_call_s_own_arguments(bus):
    cfg, session, key = bus
    service = serve(cfg, workers=1, inbox=4)
    try:  # the fuzzer sent {"key": None}: the call's own arguments are positional only
        assert request(session, key, 10, tag="t", key="k", timeout=1, session="s")["tag"] == "t"
    finally:
        stop(service)
