"""Simulated hosts on one machine: Linux network namespaces, each linked to this one by a veth pair.

For the multi-host tests and benchmarks. Each host has its own network stack and reaches this machine
(the "operator" host) at its gateway address only; a link may be shaped with a token-bucket filter
(`tc tbf`: a rate and a burst; this machine has no `netem`, so no added delay). Needs root and iproute2.
Every namespace and link made is removed on exit, also after an error.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass


@dataclass(frozen=True)
class Host:
    """One simulated host: its namespace, its own address and the gateway (this machine) it reaches."""

    name: str
    netns: str
    address: str
    gateway: str

    def prefix(self) -> list[str]:
        """The command prefix that runs a program on this host."""
        return ["ip", "netns", "exec", self.netns]


def available() -> bool:
    """Whether this process may make network namespaces (root, iproute2)."""
    return os.geteuid() == 0 and shutil.which("ip") is not None


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True)


def shape(host: Host, rate_mbit: float, burst_kb: int = 64) -> None:
    """Limits the host's link to `rate_mbit` both ways (tbf on each end of its veth pair)."""
    veth = _veth(host)
    tbf = ["tbf", "rate", f"{rate_mbit}mbit", "burst", f"{burst_kb}kb", "latency", "400ms"]
    _ip("netns", "exec", host.netns, "tc", "qdisc", "replace", "dev", f"{veth}p", "root", *tbf)
    subprocess.run(["tc", "qdisc", "replace", "dev", veth, "root", *tbf], check=True, capture_output=True)


def _veth(host: Host) -> str:
    return "tv" + host.netns.removeprefix("tsn")


def _free_subnet(seed: int) -> int:
    """A second octet s in 100-199 whose 10.s.0.0/16 no interface here uses yet: two sets of hosts made
    at once (a test beside a benchmark) would otherwise share addresses, and their links would break."""
    out = subprocess.run(["ip", "-o", "-4", "addr", "show"], capture_output=True, text=True).stdout
    used = {int(w.split(".")[1]) for w in out.split() if w.startswith("10.") and w.count(".") == 3}
    for k in range(100):
        s = 100 + (seed + k) % 100
        if s not in used:
            return s
    raise RuntimeError("no free 10.s.0.0/16 subnet in 10.100-10.199 for simulated hosts")


@contextmanager
def hosts(names: list[str] | tuple[str, ...]) -> Iterator[dict[str, Host]]:
    """Namespaces named after `names`, each reaching this machine at 10.<s>.<k>.1 over its own link."""
    tag = uuid.uuid4().hex[:5]
    subnet = _free_subnet(int(tag, 16))
    made: list[tuple[str, str]] = []
    out: dict[str, Host] = {}
    try:
        for k, name in enumerate(names, 1):
            ns, veth = f"tsn{tag}{k}", f"tv{tag}{k}"
            _ip("netns", "add", ns)
            made.append((ns, veth))
            _ip("link", "add", veth, "type", "veth", "peer", "name", f"{veth}p")
            _ip("link", "set", f"{veth}p", "netns", ns)
            _ip("addr", "add", f"10.{subnet}.{k}.1/24", "dev", veth)
            _ip("link", "set", veth, "up")
            _ip("netns", "exec", ns, "ip", "addr", "add", f"10.{subnet}.{k}.2/24", "dev", f"{veth}p")
            _ip("netns", "exec", ns, "ip", "link", "set", f"{veth}p", "up")
            _ip("netns", "exec", ns, "ip", "link", "set", "lo", "up")
            out[name] = Host(name, ns, f"10.{subnet}.{k}.2", f"10.{subnet}.{k}.1")
        yield out
    finally:
        for ns, veth in made:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
            subprocess.run(["ip", "link", "del", veth], capture_output=True)
