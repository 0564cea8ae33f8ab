"""tsnav.kernel.serve: services found through the `tsnav.services` entry points (the installed ones, and
one a later distribution declares), the one-line error for an unknown name or a bad configuration, and
one service run as its own process (`main`, `run_service`): its options reach its configuration, it
announces itself on a real router, and it stops cleanly on SIGTERM."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import tomllib
from importlib.metadata import entry_points
from pathlib import Path

import pytest

from tsnav.kernel import protocol
from tsnav.kernel.bus import Service
from tsnav.kernel.errors import UserError
from tsnav.kernel.serve import main, service_class
from tsnav.ops import local

ROOT = Path(__file__).resolve().parents[2]
INSTALLED = ("dashboard", "judge", "llm", "perception", "planner", "sim")

PROBE = '''
"""A service a later distribution adds: it writes down the configuration it was started with."""

import json
import os

from tsnav.kernel.bus import Service


class ProbeService(Service):
    name = "probe"

    def start(self, session):
        seen = {
            "instance": self.instance,
            "namespace": self.cfg.bus.namespace,
            "connect": list(self.cfg.bus.connect),
            "timeout_s": self.cfg.bus.timeout_s,
            "workers": self.cfg.sim.workers,
        }
        with open(os.environ["PROBE_OUT"], "w") as f:
            json.dump(seen, f)

    def stop(self):
        with open(os.environ["PROBE_OUT"] + ".stopped", "w") as f:
            f.write("stopped")
'''


@pytest.fixture
def later_services(tmp_path, monkeypatch):
    """A distribution on sys.path (as `pip install` would leave it) declaring two more services: `probe`,
    and `broken`, whose module does not exist."""
    (tmp_path / "tsnav_probe_service.py").write_text(PROBE)
    info = tmp_path / "tsnav_probe-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: tsnav-probe\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[tsnav.services]\n"
        "probe = tsnav_probe_service:ProbeService\n"
        "broken = tsnav_no_such_module:BrokenService\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))  # also invalidates the import caches
    yield tmp_path
    sys.modules.pop("tsnav_probe_service", None)


# ------------------------------------------------------------------------------------------ finding
def test_the_installed_services_are_the_ones_pyproject_declares():
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"][
        "tsnav.services"
    ]
    installed = {ep.name: ep.value for ep in entry_points(group="tsnav.services")}
    assert installed == declared
    assert tuple(sorted(declared)) == INSTALLED


@pytest.mark.parametrize("name", INSTALLED)
def test_each_installed_service_name_gives_its_service_class(name):
    cls = service_class(name)
    assert issubclass(cls, Service)
    assert cls.name == name  # the name its liveliness token carries
    assert cls.__module__ == f"tsnav.services.{name}.service"


def test_finding_a_service_imports_no_other_service():
    code = textwrap.dedent(
        """
        import json
        import sys
        from tsnav.kernel.serve import service_class  # the configuration's sections are imported here
        before = set(sys.modules)
        service_class("judge")
        print(json.dumps(sorted(m for m in set(sys.modules) - before if m.startswith("tsnav.services."))))
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    loaded = json.loads(out.stdout)
    assert "tsnav.services.judge.service" in loaded
    assert [m for m in loaded if not m.startswith("tsnav.services.judge.")] == []


def test_an_unknown_service_is_a_user_error_listing_the_installed_ones():
    with pytest.raises(UserError) as info:
        service_class("navigator")
    assert str(info.value) == (
        "unknown service 'navigator'; installed services: dashboard, judge, llm, perception, planner, sim"
    )


def test_a_service_declared_by_a_later_distribution_joins_and_a_broken_one_stops_only_itself(
    later_services,
):
    assert service_class("probe").__name__ == "ProbeService"
    assert service_class("judge").name == "judge"  # the broken declaration does not stop the others
    with pytest.raises(ModuleNotFoundError, match="tsnav_no_such_module"):
        service_class("broken")
    with pytest.raises(
        UserError,
        match=r"installed services: broken, dashboard, judge, llm, perception, planner, probe, sim$",
    ):
        service_class("nope")


# ------------------------------------------------------------------------------------------ main's errors
def test_main_answers_an_unknown_service_with_one_line_and_exit_code_2(capsys):
    assert main("navigator", []) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert (
        err
        == "error: unknown service 'navigator'; installed services: dashboard, judge, llm, perception, planner, sim\n"
    )


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--set", "bus.timeout_s"], "error: --set 'bus.timeout_s' must be section.key=value"),
        (["--config", "/nonexistent/lab.toml"], "error: cannot read config file /nonexistent/lab.toml"),
        (["--set", "bus.no_such_key=1"], "no_such_key"),
    ],
    ids=["a-set-without-value", "a-missing-file", "an-unknown-key"],
)
def test_main_answers_a_bad_configuration_with_one_line_and_exit_code_2(capsys, argv, says):
    assert main("judge", argv) == 2
    _, err = capsys.readouterr()
    assert err.startswith("error: ") and err.endswith("\n") and err.count("\n") == 1, err
    assert says in err


# ------------------------------------------------------------------------------------------ one process
@pytest.fixture
def router():
    system = local.start([], "serve")  # a router on a free port, and a session of ours in its namespace
    yield system
    local.stop(system)


def waited(get, done, proc: subprocess.Popen, what: str, limit_s: float = 60.0):
    """get() asked every 0.2 s until done(answer) holds; fails, saying what, if the process exits first
    or it never does (`limit_s` only bounds a hang: nothing here is timed)."""
    deadline = time.monotonic() + limit_s
    while True:
        answer = get()
        if done(answer):
            return answer
        if time.monotonic() > deadline:
            pytest.fail(f"{what}: not in {limit_s:.0f} s")
        time.sleep(0.2)


def clean_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.upper().startswith("TSNAV")}
    return {**env, **extra}


def test_a_served_service_gets_its_options_announces_itself_and_stops_on_sigterm(
    later_services, router, live_tokens
):
    out = later_services / "seen.json"
    lab = later_services / "lab.toml"
    lab.write_text("[bus]\ntimeout_s = 3.5\n")
    err = later_services / "stderr.log"
    argv = ["--connect", router.endpoint, "--set", f"bus.namespace={router.namespace}", "--config", str(lab)]
    argv += ["--instance", "probe-7", "--workers", "3"]
    env = clean_env(PYTHONPATH=str(later_services), PROBE_OUT=str(out))
    run = "import sys; from tsnav.kernel.serve import main; sys.exit(main('probe', sys.argv[1:]))"
    with err.open("wb") as stderr:
        proc = subprocess.Popen([sys.executable, "-c", run, *argv], env=env, stderr=stderr)
    try:
        selector = protocol.live_selector(router.namespace)

        def probes():
            assert proc.poll() is None, f"the probe exited with {proc.returncode}:\n{err.read_text()}"
            return [k for k in live_tokens(router.session, selector) if "/probe/" in k]

        keys = waited(probes, bool, proc, "the probe's liveliness token")
        assert len(keys) == 1
        live = protocol.LiveInfo.parse(keys[0])
        assert (live.namespace, live.service, live.instance, live.pid) == (
            router.namespace,
            "probe",
            "probe-7",
            proc.pid,
        )
        assert json.loads(out.read_text()) == {
            "instance": "probe-7",
            "namespace": router.namespace,
            "connect": [router.endpoint],  # --connect replaces the default router
            "timeout_s": 3.5,  # from --config
            "workers": 3,  # --workers is sim.workers
        }
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(30) == 0
        assert (later_services / "seen.json.stopped").read_text() == "stopped"  # its stop() ran
        # its token went with it
        waited(lambda: live_tokens(router.session, selector), lambda ks: ks == [], proc, "the token going")
        assert f"probe INFO probe probe-7 serving in namespace {router.namespace}" in err.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
