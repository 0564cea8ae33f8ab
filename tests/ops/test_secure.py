"""The locked-down deployment against a real router: mutual TLS, user/password and the roles' access control.

The test makes its own CA, certificates and passwords (tsnav.ops.secure.make_secure), runs `python -m
tsnav.kernel.router` with them and a real sim service logging in as `sim`, and then proves each refusal from
client sessions of this process: no certificate, no password, a wrong one, a certificate of another CA,
a plain tcp/ link, one role's certificate with another's password; the navigator cannot read the sim's
ground truth, the evaluator can; the monitor sees every publication under any wildcard but can neither
query the sim nor publish.
"""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import threading
import time
import urllib.request
import uuid
from dataclasses import replace
from pathlib import Path

import pytest
import zenoh

from tsnav.dataset.episodes import find_episode
from tsnav.kernel import bus, config, protocol
from tsnav.kernel.bus import NoReply, request
from tsnav.ops import local, secure
from tsnav.ops.local import free_port

PY = sys.executable


def _wait_line(path: Path, text: str, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in path.read_text(errors="replace"):
            return
        if proc.poll() is not None:
            break
        time.sleep(0.1)
    raise AssertionError(f"no {text!r} from pid {proc.pid}:\n{path.read_text(errors='replace')[-3000:]}")


class Deployment:
    def __init__(self, folder: secure.SecureFolder, endpoint: str, ns: str, logs: list[Path]):
        self.folder, self.endpoint, self.ns, self.logs = folder, endpoint, ns, logs

    def conf(self, role: str | None = None, edit=None) -> zenoh.Config:
        """A client's Zenoh config: the role's file (optionally edited), tsnav's own settings over it."""
        tree = json.loads(self.folder.config(role or "navigator").read_text())
        if edit is not None:
            edit(tree)
        path = self.folder.path / f"test-{uuid.uuid4().hex[:8]}.json5"
        path.write_text(json.dumps(tree))
        cfg = config.load(None, [f"bus.namespace={self.ns}"], env={})
        b = replace(cfg.bus, zenoh_config=str(path), mode="client", connect=(self.endpoint,))
        return bus.zenoh_config(b, listen=[])

    def session(self, role: str, edit=None) -> zenoh.Session:
        return zenoh.open(self.conf(role, edit))


@pytest.fixture(scope="module")
def deployment(tmp_path_factory) -> Deployment:
    tmp = tmp_path_factory.mktemp("secure")
    port = free_port()
    endpoint = f"tls/127.0.0.1:{port}"
    folder = secure.make_secure(tmp / "secrets", [endpoint])
    ns = f"sec{uuid.uuid4().hex[:6]}"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "RUST_LOG": "info"}
    common = ["--set", f"bus.namespace={ns}"]
    procs, logs = [], []

    def spawn(args: list[str], name: str) -> tuple[subprocess.Popen, Path]:
        log = tmp / f"{name}.log"
        procs.append(subprocess.Popen(args, stdout=log.open("w"), stderr=subprocess.STDOUT, env=env))
        logs.append(log)
        return procs[-1], log

    router, rlog = spawn(
        [
            PY,
            "-m",
            "tsnav.kernel.router",
            *common,
            "--set",
            f"bus.zenoh_config={folder.router}",
            "--set",
            f'bus.router_listen=["{endpoint}"]',
        ],
        "router",
    )
    _wait_line(rlog, "router listening", router)
    sim, slog = spawn(
        [
            PY,
            "-m",
            "tsnav.services.sim",
            *common,
            "--set",
            f"bus.zenoh_config={folder.config('sim')}",
            "--set",
            "bus.mode=client",
            "--connect",
            endpoint,
        ],
        "sim",
    )
    d = Deployment(folder, endpoint, ns, logs)
    try:
        with d.session("monitor") as s:
            deadline = time.monotonic() + 60
            while not list(s.liveliness().get(protocol.live_selector(ns), timeout=1)):
                assert sim.poll() is None and time.monotonic() < deadline, slog.read_text()[-3000:]
        yield d
    finally:
        local.stop_processes(procs)


def _episode() -> dict:
    e = find_episode("val_unseen:0")
    return {
        "episode_id": e.episode_id,
        "scene": e.scene,
        "start_position": list(e.start_position),
        "start_heading": e.start_heading,
    }


def test_the_secrets_are_readable_by_their_owner_only(deployment):
    folder = deployment.folder.path
    assert stat.S_IMODE(folder.stat().st_mode) == 0o700
    files = list(folder.glob("*.pem")) + list(folder.glob("*.json5")) + [folder / "credentials.txt"]
    made = [f for f in files if not f.name.startswith("test-")]
    assert len(made) > 20
    assert all(stat.S_IMODE(f.stat().st_mode) == 0o600 for f in made)


def test_the_access_control_denies_by_default_and_needs_certificate_and_user_together():
    acl = secure.access_control()
    assert acl["enabled"] and acl["default_permission"] == "deny"
    assert {s["id"] for s in acl["subjects"]} == set(secure.ROLES)  # a subject for every role
    for s in acl["subjects"]:
        assert s["cert_common_names"] == [s["id"]] and s["usernames"] == [secure.user_of(s["id"])]
    nav = [k for g in secure.ROLES["navigator"] for k in g.keys]
    assert not any(k.endswith(("trajectory", "geodesic")) for k in nav)
    monitor = secure.ROLES["monitor"]
    assert not any(g.flow == "ingress" and "put" in g.messages for g in monitor)
    assert not any("sim" in k for g in monitor if "query" in g.messages for k in g.keys)


def test_the_navigator_drives_but_cannot_read_ground_truth_and_the_evaluator_can(deployment):
    d = deployment
    key = lambda op: protocol.sim_key(d.ns, 0, op)  # noqa: E731
    with d.session("navigator") as nav:
        reset = request(nav, key("reset"), 60, episode=_episode(), panorama=False)
        assert reset["episode_id"] == find_episode("val_unseen:0").episode_id
        assert request(nav, key("act"), 30, action="TURN_LEFT", panorama=False)["pose"]
        goal = list(find_episode("val_unseen:0").goal_position)
        for op, fields in (("trajectory", {}), ("geodesic", {"goal": goal})):
            with pytest.raises(NoReply):
                request(nav, key(op), 3, **fields)
    with d.session("evaluator") as ev:
        assert len(request(ev, key("trajectory"), 30)["positions"]) >= 1
        assert (request(ev, key("geodesic"), 30, goal=goal)["distances"] > 0).all()


def test_perception_and_the_navigator_fetch_frames_and_the_monitor_cannot(deployment):
    """Perception fetches each panorama it describes from the sim (nav.perception_fetches): under the
    access control too, or every decision falls back to a second render carried by the navigator."""
    d = deployment
    key = lambda op: protocol.sim_key(d.ns, 0, op)  # noqa: E731
    with d.session("evaluator") as ev, d.session("perception") as per, d.session("monitor") as mon:
        request(ev, key("reset"), 60, episode=_episode(), panorama=False)
        seen = request(ev, key("observe"), 30, panorama=True, pixels=False)["panorama"]
        assert "rgb" not in seen and "rgb_jpeg" not in seen, sorted(seen)
        for s in (per, ev):
            got = request(s, key("frame"), 30, frame=seen["frame"])["panorama"]
            assert got["frame"] == seen["frame"] and got["views"] == 12
        with pytest.raises(NoReply):
            request(mon, key("frame"), 3, frame=seen["frame"])


def test_the_monitor_sees_every_publication_under_any_wildcard_and_can_neither_query_nor_publish(deployment):
    d = deployment
    got: dict[str, list[str]] = {}
    lock = threading.Lock()
    wildcards = ("**", "tsnav/**", f"tsnav/{d.ns}/**", "tsnav/*/sim/**", f"tsnav/{d.ns}/sim/0/pose")
    with d.session("monitor") as mon, d.session("evaluator") as ev:

        def on(k):
            def cb(sample):
                with lock:
                    got.setdefault(k, []).append(str(sample.key_expr))

            return cb

        subs = [mon.declare_subscriber(k, on(k)) for k in wildcards]
        heard: list[str] = []
        ev_sub = ev.declare_subscriber(f"tsnav/{d.ns}/**", lambda s: heard.append(str(s.key_expr)))
        time.sleep(1.0)
        request(ev, protocol.sim_key(d.ns, 0, "reset"), 60, episode=_episode(), panorama=False)
        request(ev, protocol.sim_key(d.ns, 0, "act"), 30, action="TURN_LEFT", panorama=False)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and set(got) != set(wildcards):
            time.sleep(0.1)
        assert set(got) == set(wildcards), got
        assert all(f"tsnav/{d.ns}/sim/0/pose" in keys for keys in got.values())
        with pytest.raises(NoReply):
            request(mon, protocol.sim_key(d.ns, 0, "observe"), 3)
        heard.clear()
        mon.put(f"tsnav/{d.ns}/episode/x/events", b"forged")
        mon.put(f"tsnav/{d.ns}/sim/0/pose", b"forged")
        time.sleep(1.0)
        assert heard == []
        for s in (*subs, ev_sub):
            s.undeclare()


def test_a_service_is_confined_to_its_own_keys(deployment, live_tokens):
    """A compromised perception cannot pose as the sim: its queryable, token and poses on the sim's
    keys reach nobody."""
    d = deployment
    with d.session("perception") as rogue, d.session("evaluator") as ev:
        fake = rogue.declare_queryable(
            protocol.sim_key(d.ns, 7, "reset"), lambda q: q.reply(q.key_expr, protocol.encode({"ok": True}))
        )
        token = rogue.liveliness().declare_token(f"tsnav/@live/{d.ns}/sim/rogue/h/1/v/0")
        heard: list[str] = []
        sub = ev.declare_subscriber(f"tsnav/{d.ns}/sim/**", lambda s: heard.append(str(s.key_expr)))
        time.sleep(1.0)
        rogue.put(protocol.sim_key(d.ns, 0, "pose"), b"forged")
        with pytest.raises(NoReply):
            request(ev, protocol.sim_key(d.ns, 7, "reset"), 3, episode=_episode())
        live = live_tokens(ev, f"tsnav/@live/{d.ns}/**", lambda k: any("/sim/" in x for x in k))
        assert not any("rogue" in k for k in live) and any("/sim/" in k for k in live)
        assert heard == []
        for x in (fake, token, sub):
            x.undeclare()


def _refused(d: Deployment, role: str, edit) -> bool:
    try:
        s = d.session(role, edit)
    except zenoh.ZError:
        return True
    try:  # opened: it must still be able to do nothing (an error reply is an answer too)
        request(s, protocol.sim_key(d.ns, 0, "observe"), 3)
    except NoReply:
        return True
    except bus.RemoteError:
        return False
    finally:
        s.close()
    return False


def _no_password(tree):
    del tree["transport"]["auth"]


def _wrong_password(tree):
    tree["transport"]["auth"]["usrpwd"]["password"] = "guess"


def _no_certificate(tree):
    tls = tree["transport"]["link"]["tls"]
    del tls["connect_private_key"], tls["connect_certificate"]
    tls["enable_mtls"] = False


def test_a_client_without_both_credentials_is_refused(deployment, tmp_path):
    d = deployment
    other = secure.make_secure(tmp_path / "other", [d.endpoint])  # a CA the router does not know

    def other_ca(tree):
        tls = tree["transport"]["link"]["tls"]
        tls["connect_private_key"] = str(other.path / "navigator-key.pem")
        tls["connect_certificate"] = str(other.path / "navigator.pem")

    def borrowed_password(tree):  # the navigator's certificate with the evaluator's user and password
        ev = json.loads(d.folder.config("evaluator").read_text())
        tree["transport"]["auth"] = ev["transport"]["auth"]

    for edit in (_no_password, _wrong_password, _no_certificate, other_ca, borrowed_password):
        assert _refused(d, "navigator", edit), edit.__name__
    with pytest.raises(zenoh.ZError):  # no TLS at all
        zenoh.open(
            bus.zenoh_config(
                config.load(None, [], env={}).bus,
                mode="client",
                connect=[d.endpoint.replace("tls/", "tcp/")],
                listen=[],
            )
        )


def test_no_password_reaches_a_log(deployment):
    passwords = [
        line.split(":", 1)[1].strip()
        for line in (deployment.folder.path / "credentials.txt").read_text().splitlines()
    ]
    assert len(passwords) == len(secure.ROLES)
    for log in deployment.logs:
        text = log.read_text(errors="replace")
        assert text, log
        assert not any(p in text for p in passwords), log


def test_the_password_acl_admits_each_role_to_its_own_part_over_plain_links(tmp_path):
    """deploy/acl/'s router (user/password, the same roles, no TLS): the navigator finds the sim's worker
    and drives it, and is refused the ground truth that the evaluator gets."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    users = ["tsnav-router", *(secure.user_of(r) for r in secure.ROLES)]
    creds = tmp_path / "credentials.txt"
    creds.write_text("".join(f"{u}:pw-{u}\n" for u in users))
    router_file = tmp_path / "router.json5"
    router_file.write_text(
        json.dumps(secure.password_router_config([endpoint], str(creds), "pw-tsnav-router"))
    )
    ns = f"pwd{uuid.uuid4().hex[:6]}"

    def conf(role: str) -> tuple[Path, zenoh.Config]:
        user = secure.user_of(role)
        path = tmp_path / f"{role}.json5"
        path.write_text(
            json.dumps(
                {
                    "mode": "client",
                    "transport": {"auth": {"usrpwd": {"user": user, "password": f"pw-{user}"}}},
                }
            )
        )
        cfg = config.load(None, [f"bus.namespace={ns}"], env={})
        return path, bus.zenoh_config(
            replace(cfg.bus, zenoh_config=str(path), mode="client", connect=(endpoint,)), listen=[]
        )

    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    common = ["--set", f"bus.namespace={ns}"]
    logs = {n: tmp_path / f"{n}.log" for n in ("router", "sim")}
    procs = [
        subprocess.Popen(
            [PY, "-m", "tsnav.kernel.router", *common, "--set", f"bus.zenoh_config={router_file}",
             "--set", f'bus.router_listen=["{endpoint}"]'],
            stdout=logs["router"].open("w"), stderr=subprocess.STDOUT, env=env,
        )
    ]  # fmt: skip
    try:
        _wait_line(logs["router"], "router listening", procs[0])
        sim_file, _ = conf("sim")
        procs.append(
            subprocess.Popen(
                [PY, "-m", "tsnav.services.sim", *common, "--set", f"bus.zenoh_config={sim_file}",
                 "--set", "bus.mode=client", "--connect", endpoint],
                stdout=logs["sim"].open("w"), stderr=subprocess.STDOUT, env=env,
            )
        )  # fmt: skip
        _wait_line(logs["sim"], "serving", procs[1])
        key = lambda op: protocol.sim_key(ns, 0, op)  # noqa: E731
        with zenoh.open(conf("navigator")[1]) as nav:
            assert list(bus.sim_workers(nav, ns, timeout=20)) == [0]  # discovery: sim/*/info
            assert request(nav, key("reset"), 60, episode=_episode(), panorama=False)["episode_id"]
            with pytest.raises(NoReply):
                request(nav, key("trajectory"), 3)
        with zenoh.open(conf("evaluator")[1]) as ev:
            assert len(request(ev, key("trajectory"), 30)["positions"]) >= 1
    finally:
        local.stop_processes(procs)


def test_the_folder_maker_refuses_plain_endpoints_and_never_overwrites_secrets(tmp_path):
    assert secure.tls_endpoints(["tcp/0.0.0.0:7447", "tls/[::1]:7448"]) == [
        "tls/0.0.0.0:7447",
        "tls/[::1]:7448",
    ]
    with pytest.raises(ValueError, match="udp"):
        secure.tls_endpoints(["udp/127.0.0.1:7447"])
    assert secure.main([str(tmp_path / "a"), "--listen", "tcp/127.0.0.1:7447"]) == 2
    assert (
        secure.main([str(tmp_path / "b"), "--listen", "tls/0.0.0.0:7447", "--connect", "tls/router.lab:7447"])
        == 0
    )
    made = secure.SecureFolder(tmp_path / "b")
    assert made.exists()
    assert json.loads(made.config("sim").read_text())["connect"]["endpoints"] == ["tls/router.lab:7447"]
    before = made.ca.read_bytes()
    assert secure.main([str(tmp_path / "b"), "--listen", "tls/0.0.0.0:7447"]) == 2
    assert made.ca.read_bytes() == before


def test_a_client_keeps_its_own_zenoh_file_and_takes_none_when_no_secure_system_runs(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    cfg = config.load(None, ["bus.namespace=nosecure"], env={})
    assert secure.as_role(cfg, "monitor") == cfg
    own = replace(cfg, bus=replace(cfg.bus, zenoh_config="mine.json5"))
    assert secure.as_role(own, "monitor") == own


# ------------------------------------------------------------------------------ tsnav up --secure
def _tsnav(args: list[str], env: dict, timeout: float = 180) -> subprocess.CompletedProcess:
    return subprocess.run(
        [PY, "-m", "tsnav", *args], capture_output=True, text=True, env=env, timeout=timeout
    )


@pytest.mark.slow
def test_up_secure_runs_the_whole_system_locked_down_and_its_clients_log_in_by_themselves(tmp_path):
    ns, port, page = f"su{uuid.uuid4().hex[:6]}", free_port(), free_port()
    env = {k: v for k, v in os.environ.items() if not k.upper().startswith("TSNAV")}
    env.update(XDG_RUNTIME_DIR=str(tmp_path), PYTHONUNBUFFERED="1", COLUMNS="200")
    env.setdefault("MUJOCO_GL", "egl")
    sets = ["--set", f"bus.namespace={ns}", "--set", f'bus.router_listen=["tcp/127.0.0.1:{port}"]']
    log = tmp_path / "up.log"
    up = subprocess.Popen(
        [
            PY,
            "-m",
            "tsnav",
            "up",
            "--secure",
            "--workers",
            "1",
            "--dashboard",
            "--set",
            f"dashboard.port={page}",
            *sets,
        ],
        stdout=log.open("w"),
        stderr=subprocess.STDOUT,
        env=env,
    )
    folder = tmp_path / "tsnav" / "run" / f"{ns}.secure"
    try:
        _wait_line(log, "service(s) up in", up, timeout=180)
        state = json.loads((tmp_path / "tsnav" / "run" / f"{ns}.json").read_text())
        assert state["secure"] == str(folder) and state["connect"] == [f"tls/127.0.0.1:{port}"]
        assert stat.S_IMODE(folder.stat().st_mode) == 0o700
        secrets = list(folder.iterdir())
        assert secrets and all(stat.S_IMODE(f.stat().st_mode) == 0o600 for f in secrets)
        # status logs in as the monitor, nav as the evaluator, with nothing but the namespace given
        status = _tsnav(["status", "--format", "json", "--set", f"bus.namespace={ns}"], env)
        assert status.returncode == 0, status.stderr
        live = {s["service"] for s in json.loads(status.stdout)}
        assert live == {"sim", "perception", "planner", "judge", "dashboard"}
        # a tap on `**` records what the episode publishes, as the monitor
        mcap = tmp_path / "all.mcap"
        tap = subprocess.Popen(
            [
                PY,
                "-m",
                "tsnav",
                "tap",
                "**",
                "--record",
                str(mcap),
                "--duration",
                "120",
                "--set",
                f"bus.namespace={ns}",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        time.sleep(2.0)
        nav = _tsnav(
            [
                "nav",
                "--episode",
                "val_unseen:0",
                "--out",
                str(tmp_path / "nav"),
                "--set",
                f"bus.namespace={ns}",
                "--set",
                "nav.max_steps=3",
            ],
            env,
        )
        assert nav.returncode == 0, nav.stdout + nav.stderr
        assert "using the running tsnav system" in nav.stdout
        tap.send_signal(signal.SIGINT)
        tap_err = tap.communicate(timeout=30)[1]
        assert tap.returncode == 0, tap_err
        from mcap.reader import make_reader

        with mcap.open("rb") as f:
            topics = {channel.topic for _, channel, _ in make_reader(f).iter_messages()}
        assert any(t.endswith("/pose") for t in topics) and any("/episode/" in t for t in topics), topics
        record = json.loads((tmp_path / "nav" / "record.json").read_text())
        assert "metrics" in record  # scored: the evaluator read the trajectory and the geodesics
        # the dashboard, a monitor, saw the episode; the evaluator's outcome reached it too
        with urllib.request.urlopen(f"http://127.0.0.1:{page}/state", timeout=10) as r:
            shown = json.loads(r.read())["episodes"]["val_unseen_0000"]
        assert shown["plan"] and shown["outcome"]["metrics"] == record["metrics"]
        # the same status without the role's files is turned away at the door
        (tmp_path / "plain.json5").write_text("{}")
        plain = _tsnav(
            [
                "status",
                "--connect",
                f"tcp/127.0.0.1:{port}",
                "--set",
                f"bus.namespace={ns}",
                "--set",
                f"bus.zenoh_config={tmp_path / 'plain.json5'}",
            ],
            env,
        )
        assert "no router answers" in plain.stdout + plain.stderr
        assert plain.returncode != 0
        passwords = [line.split(":", 1)[1] for line in (folder / "credentials.txt").read_text().splitlines()]
        seen = status.stdout + status.stderr + nav.stdout + nav.stderr + log.read_text() + tap_err
        seen += mcap.read_bytes().decode("latin-1")
        seen += "".join(
            p.read_text(errors="replace")
            for p in (tmp_path / "nav").rglob("*")
            if p.is_file() and p.suffix in (".json", ".jsonl", ".log", ".txt")
        )
        assert passwords and not any(p in seen for p in passwords)
    finally:
        up.terminate()
        up.wait(60)
    assert not folder.exists()  # the run's secrets went with it
