"""deploy/README.md's multi-host recipe on one machine, and the deploy files themselves.

Every role is its own process and they meet only through the router's endpoint: the router alone
(`python -m tsnav.kernel.router`), the sim joined with `tsnav serve sim --connect EP` (no listen endpoints, so
nothing can reach it except through the router), a client doing reset/act/observe, and `tsnav status`
from a fourth process. The planner and judge run the same way as `python -m tsnav.services.<name>`, each
with its own configuration file, as they would on hosts of their own.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import uuid
from pathlib import Path

import pytest
import zenoh

from tsnav.kernel.config import load
from tsnav.llm.schemas import parse_backward, parse_forward, parse_now
from tsnav.ops import secure
from tsnav.ops.local import free_port

PY = sys.executable
DEPLOY = Path(__file__).resolve().parents[2] / "deploy"

CLIENT = r"""
import json, sys
from tsnav.kernel import bus, config, protocol
from tsnav.dataset.episodes import find_episode

ns, endpoint = sys.argv[1], sys.argv[2]
cfg = config.load(None, [f"bus.namespace={ns}", f'bus.connect=["{endpoint}"]', "bus.mode=client"], env={})
e = find_episode("val_unseen:0")
episode = {"episode_id": e.episode_id, "scene": e.scene, "start_position": list(e.start_position),
           "start_heading": e.start_heading}
with bus.open_session(cfg.bus, listen=[]) as s:
    key = lambda op: protocol.sim_key(ns, 0, op)
    reset = bus.request(s, key("reset"), 60, episode=episode, panorama=False)
    act = bus.request(s, key("act"), 30, action="TURN_LEFT", panorama=False)
    obs = bus.request(s, key("observe"), 30)
    print(json.dumps({"episode": e.episode_id, "reset_episode": reset["episode_id"],
                      "heading": [reset["pose"]["heading"], act["pose"]["heading"]],
                      "views": obs["panorama"]["views"]}))
"""


REASONER_CLIENT = r"""
import json, sys
from tsnav.kernel import bus, config, protocol

ns, endpoint = sys.argv[1], sys.argv[2]
cfg = config.load(None, [f"bus.namespace={ns}", f'bus.connect=["{endpoint}"]', "bus.mode=client"], env={})
door = {"index": 0, "heading": -1.5, "heading_word": "left", "distance": 2.0,
        "description": "a doorway into a hallway", "room": "bedroom", "leads_to": "hallway", "objects": []}
fridge = {"index": 1, "heading": 0.2, "heading_word": "ahead", "distance": 1.2,
          "description": "a white refrigerator 2.6 m ahead", "room": "kitchen",
          "objects": [{"name": "white refrigerator", "heading": 0.2, "distance": 2.6}]}
step = {"seen": "a white refrigerator 0.6 m ahead", "room": "kitchen", "distance_m": 1.2, "turn_deg": 10.0}
with bus.open_session(cfg.bus, listen=[]) as s:
    key = lambda service, op: protocol.service_key(ns, service, op)
    out = {"forward": bus.request(s, key("planner", "forward"), 30,
                                  instruction="Walk out of the bedroom and turn left. Stop next to the fridge.")}
    last = out["forward"]["sub_instructions"][-1]
    out["now"] = bus.request(s, key("planner", "now"), 30, sub_instruction=last["text"],
                             landmarks=last["landmarks"], candidates=[door, fridge], history=[])
    out["backward"] = bus.request(s, key("judge", "backward"), 30, finished=["Walk out of the bedroom."],
                                  current=last["text"], current_landmarks=last["landmarks"], replay=[step] * 3)
    try:
        bus.request(s, key("planner", "now"), 30, sub_instruction="Go.", candidates=[door, fridge, door])
    except bus.RemoteError as exc:
        out["refused"] = [exc.code, exc.message]
    print(json.dumps(out))
"""


def env_for(tmp: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.upper().startswith("TSNAV")}
    env.update(XDG_RUNTIME_DIR=str(tmp), PYTHONUNBUFFERED="1", COLUMNS="200")
    return env


def listening_sockets(pid: int) -> int | None:
    """How many TCP sockets a process listens on (None where /proc cannot tell)."""
    inodes = set()
    try:
        fds = os.listdir(f"/proc/{pid}/fd")
    except OSError:
        return None
    for fd in fds:
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    count = 0
    for table in ("tcp", "tcp6"):
        try:
            rows = Path(f"/proc/{pid}/net/{table}").read_text().splitlines()[1:]
        except OSError:
            continue
        count += sum(1 for row in rows if row.split()[3] == "0A" and row.split()[9] in inodes)
    return count


class Lines:
    """A process's stderr lines, read on a thread; wait_for() blocks until one contains a needle."""

    def __init__(self, proc: subprocess.Popen):
        self.proc, self.lines, self.cond = proc, [], threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stderr:
            with self.cond:
                self.lines.append(line.rstrip("\n"))
                self.cond.notify_all()

    def wait_for(self, needle: str, timeout: float = 30) -> None:
        with self.cond:
            if not self.cond.wait_for(lambda: any(needle in x for x in self.lines), timeout):
                raise AssertionError(
                    f"no {needle!r} from {self.proc.args} (rc {self.proc.poll()}): {self.lines}"
                )


def stop(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            return proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
    return proc.wait(timeout=10)


def spawn(args: list[str], env: dict, procs: list) -> subprocess.Popen:
    """One "host's" process, its stderr kept for `Lines`, registered in `procs` for the clean-up."""
    proc = subprocess.Popen(args, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=env)
    procs.append(proc)
    return proc


def start_router(ep: str, env: dict, procs: list) -> subprocess.Popen:
    """Host A: `python -m tsnav.kernel.router` on its own, waited for until it listens."""
    router = spawn([PY, "-m", "tsnav.kernel.router", "--listen", ep], env, procs)
    Lines(router).wait_for("router listening on")
    return router


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["client", "peer"])
def test_router_sim_client_and_status_meet_only_through_the_router(mode, tmp_path):
    ns, port = f"m{uuid.uuid4().hex[:10]}", free_port()
    ep = f"tcp/127.0.0.1:{port}"
    env = env_for(tmp_path)
    procs: list[subprocess.Popen] = []

    def status() -> subprocess.CompletedProcess:  # "host D": knows nothing but the router's endpoint
        return subprocess.run(
            [PY, "-m", "tsnav", "status", "--connect", ep, "--namespace", ns, "--format", "json"],
            capture_output=True,
            text=True,
            env=env,
            timeout=60,
        )

    try:
        # host A: the router on its own
        router = start_router(ep, env, procs)
        empty = subprocess.run(
            [PY, "-m", "tsnav", "status", "--connect", ep, "--namespace", ns],
            capture_output=True,
            text=True,
            env=env,
            timeout=60,
        )
        assert empty.returncode == 0 and f"no services are alive in namespace {ns}" in empty.stdout
        # host A (or any): the sim joins through the endpoint, listening on nothing itself
        sim = spawn(
            [
                PY,
                "-m",
                "tsnav",
                "serve",
                "sim",
                "--connect",
                ep,
                "--instance",
                "host-a-sim",
                "--set",
                f"bus.namespace={ns}",
                "--set",
                f"bus.mode={mode}",
                "--set",
                "bus.listen=[]",  # a peer that accepts no direct links: only the router reaches it
                "--set",
                "bus.shared_memory=false",
            ],
            env,
            procs,
        )
        Lines(sim).wait_for("serving in namespace")
        assert listening_sockets(router.pid) in (None, 1)
        assert listening_sockets(sim.pid) in (None, 0)  # reachable only through its link to the router
        # host B: a client drives an episode
        out = subprocess.run([PY, "-c", CLIENT, ns, ep], capture_output=True, text=True, env=env, timeout=90)
        assert out.returncode == 0, out.stderr
        got = json.loads(out.stdout.strip().splitlines()[-1])
        assert got["reset_episode"] == got["episode"] and got["views"] == 12
        assert got["heading"][0] != got["heading"][1]
        # host D: status lists the sim, with its pid and instance
        listed = status()
        assert listed.returncode == 0, listed.stderr
        rows = json.loads(listed.stdout)
        assert [(r["service"], r["instance"], r["pid"]) for r in rows] == [("sim", "host-a-sim", sim.pid)]
        # the sim leaves cleanly on SIGTERM, and status sees it gone
        assert stop(sim) == 0
        assert json.loads(status().stdout) == []
        assert stop(router) == 0
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["client", "peer"])
def test_planner_and_judge_on_hosts_of_their_own_answer_through_the_router(mode, tmp_path):
    ns, port = f"r{uuid.uuid4().hex[:10]}", free_port()
    ep = f"tcp/127.0.0.1:{port}"
    env = env_for(tmp_path)
    bus = f'[bus]\nnamespace = "{ns}"\nmode = "{mode}"\nlisten = []\nshared_memory = false\n'
    # each host's own file; the limits are not the defaults, so the answers show which file was read
    configs = {
        "planner": bus + "[planner]\nmax_candidates = 2\n",
        "judge": bus + "[judge]\nmax_replay = 2\n",
    }
    procs: list[subprocess.Popen] = []

    def status() -> list[dict]:
        out = subprocess.run(
            [PY, "-m", "tsnav", "status", "--connect", ep, "--namespace", ns, "--format", "json"],
            capture_output=True,
            text=True,
            env=env,
            timeout=60,
        )
        assert out.returncode == 0, out.stderr
        return json.loads(out.stdout)

    try:
        router = start_router(ep, env, procs)
        started = {}
        for name, text in configs.items():
            path = tmp_path / f"{name}.toml"
            path.write_text(text)
            cmd = [PY, "-m", f"tsnav.services.{name}", "--connect", ep, "--config", str(path)]
            started[name] = spawn([*cmd, "--instance", f"{name}-host"], env, procs)
        for proc in started.values():
            Lines(proc).wait_for("serving in namespace")
            assert listening_sockets(proc.pid) in (None, 0)  # reachable only through the router
        out = subprocess.run(
            [PY, "-c", REASONER_CLIENT, ns, ep], capture_output=True, text=True, env=env, timeout=90
        )
        assert out.returncode == 0, out.stderr
        got = json.loads(out.stdout.strip().splitlines()[-1])
        # schema-valid answers, from the rules reasoner, served by the processes started above
        assert len(parse_forward(got["forward"]).sub_instructions) >= 2
        assert parse_now(got["now"], 2).choice == 1
        parse_backward(got["backward"])
        for stage, served_by in (("forward", "planner"), ("now", "planner"), ("backward", "judge")):
            call = got[stage]["call"]
            assert (call["stage"], call["backend"], call["fallback"]) == (stage, "rules", False)
            assert got[stage]["served_by"] == f"{served_by}-host"
        # each process read its own file: the judge kept 2 of 3 replay steps, the planner takes 2 candidates
        assert got["backward"]["replay_dropped"] == 1
        assert got["refused"] == ["bad_request", "3 candidates; at most 2 are served"]
        rows = {(r["service"], r["instance"], r["pid"]) for r in status()}
        assert rows == {(name, f"{name}-host", p.pid) for name, p in started.items()}
        for proc in started.values():
            assert stop(proc) == 0
        assert status() == []
        assert stop(router) == 0
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)


def test_serve_with_an_unreachable_router_is_a_one_line_error(tmp_path):
    out = subprocess.run(
        [
            PY,
            "-m",
            "tsnav",
            "serve",
            "sim",
            "--connect",
            f"tcp/127.0.0.1:{free_port()}",
            "--set",
            "bus.mode=client",
        ],
        capture_output=True,
        text=True,
        env=env_for(tmp_path),
        timeout=60,
    )
    assert out.returncode == 2 and "sim cannot join the bus at tcp/127.0.0.1:" in out.stderr
    assert "Traceback" not in out.stderr


JSON5 = sorted(DEPLOY.rglob("*.json5"))


def test_the_deploy_folder_has_the_documented_files():
    names = {str(p.relative_to(DEPLOY)) for p in DEPLOY.rglob("*") if p.is_file()}
    assert {
        "README.md",
        "router-single-host.json5",
        "router-multi-host.json5",
        "tsnav-router-sim.toml",
        "tsnav-reasoners.toml",
        "tsnav-perception.toml",
        "tsnav-operator.toml",
        "tls/router-tls.json5",
        "tls/client-tls.json5",
        "tls/make-certs.sh",
        "auth/router-usrpwd.json5",
        "auth/client-usrpwd.json5",
        "auth/credentials.txt",
        "acl/router-acl.json5",
        "secure/router-secure.json5",
    } <= names


@pytest.mark.parametrize("path", JSON5, ids=[str(p.relative_to(DEPLOY)) for p in JSON5])
def test_every_zenoh_config_loads(path):
    conf = zenoh.Config.from_file(str(path))
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    mode = json.loads(conf.get_json("mode"))
    assert mode == ("client" if "client" in path.name else "router")


def test_the_password_acl_in_deploy_is_the_one_tsnav_writes():
    """deploy/acl/ enforces the roles of tsnav.ops.secure, as `tsnav up --secure` does: a copy kept by
    hand had gone stale (no llm, monitor or dashboard role; no rule for `sim/*/info` or the progress)."""
    conf = zenoh.Config.from_file(str(DEPLOY / "acl" / "router-acl.json5"))
    ours = secure.password_router_config(
        ["tcp/192.0.2.10:7447"], "deploy/auth/credentials.txt", "change-me-router"
    )
    for key in ("mode", "listen/endpoints", "transport/auth/usrpwd"):
        want = ours
        for part in key.split("/"):
            want = want[part]
        assert json.loads(conf.get_json(key)) == want, key
    acl = ours["access_control"]
    shipped = json.loads(conf.get_json("access_control"))  # zenoh adds its defaults to each subject
    assert {k: shipped[k] for k in ("enabled", "default_permission", "rules", "policies")} == {
        k: acl[k] for k in ("enabled", "default_permission", "rules", "policies")
    }
    assert [{k: s[k] for k in ("id", "usernames")} for s in shipped["subjects"]] == acl["subjects"]
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    assert {s["id"] for s in acl["subjects"]} == set(secure.ROLES)
    assert all(set(s) == {"id", "usernames"} for s in acl["subjects"])  # no certificates on plain links
    rules = {r["id"]: r for r in acl["rules"]}
    navigator = next(p for p in acl["policies"] if p["id"] == "navigator")
    reads = [k for name in navigator["rules"] for k in rules[name]["key_exprs"]]
    assert "tsnav/*/sim/*/info" in reads
    assert not any(k.endswith(("trajectory", "geodesic")) or k == "tsnav/*/sim/**" for k in reads)
    users = {line.split(":")[0] for line in (DEPLOY / "auth" / "credentials.txt").read_text().split()}
    assert {u for s in acl["subjects"] for u in s["usernames"]} | {"tsnav-router"} == users


def test_the_password_acl_is_written_by_the_command_it_names(tmp_path):
    path = tmp_path / "router-acl.json5"
    assert secure.main([str(path), "--password-acl", "--listen", "tcp/192.0.2.10:7447"]) == 0
    assert path.read_text() == (DEPLOY / "acl" / "router-acl.json5").read_text()


def test_the_secure_router_in_deploy_is_the_one_tsnav_writes():
    from tsnav.ops.secure import router_config

    conf = zenoh.Config.from_file(str(DEPLOY / "secure" / "router-secure.json5"))
    ours = router_config(
        Path("/etc/tsnav/secure"), ["tls/192.0.2.10:7447"], "written-by-python-m-tsnav-secure"
    )
    shipped = {
        k: json.loads(conf.get_json(k))
        for k in ("listen/endpoints", "transport/link", "transport/auth/usrpwd")
    }
    assert shipped["listen/endpoints"] == ours["listen"]["endpoints"]
    assert shipped["transport/link"]["protocols"] == ["tls"]
    assert {k: shipped["transport/link"]["tls"][k] for k in ours["transport"]["link"]["tls"]} == ours[
        "transport"
    ]["link"]["tls"]
    acl = json.loads(conf.get_json("access_control"))
    mine = ours["access_control"]
    assert {k: acl[k] for k in ("enabled", "default_permission", "rules", "policies")} == {
        k: mine[k] for k in ("enabled", "default_permission", "rules", "policies")
    }
    assert [{k: s[k] for k in ("id", "cert_common_names", "usernames")} for s in acl["subjects"]] == mine[
        "subjects"
    ]


ROLES = {
    "router-sim": ["sim"],
    "reasoners": ["planner", "judge"],
    "perception": ["perception"],
    "operator": [],
}


@pytest.mark.parametrize("role", sorted(ROLES))
def test_the_role_configs_load(role):
    cfg = load(DEPLOY / f"tsnav-{role}.toml", env={})
    assert cfg.bus.namespace == "lab"
    assert any(e.endswith(":7447") for e in cfg.bus.connect)
    if role == "router-sim":
        assert "tcp/192.0.2.10:7447" in cfg.bus.router_listen and cfg.bus.mode == "peer"
    else:  # every other host reaches the router's host as a client, listening on nothing
        assert cfg.bus.connect == ("tcp/192.0.2.10:7447",) and cfg.bus.mode == "client"
    if ROLES[role]:
        assert list(cfg.up.services) == ROLES[role]


@pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl is not installed")
def test_make_certs_writes_a_ca_a_router_and_role_certificates(tmp_path):
    out = subprocess.run(
        ["sh", str(DEPLOY / "tls" / "make-certs.sh"), str(tmp_path / "certs"), "127.0.0.1", "router.lab"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    certs = tmp_path / "certs"
    for name in ("ca", "router", *secure.ROLES):
        assert (certs / f"{name}.pem").exists()
    text = subprocess.run(
        ["openssl", "x509", "-in", str(certs / "router.pem"), "-noout", "-text"],
        capture_output=True,
        text=True,
        timeout=30,
    ).stdout
    assert "IP Address:127.0.0.1" in text and "DNS:router.lab" in text
    assert (certs / "sim-key.pem").stat().st_mode & 0o077 == 0
