"""A locked-down tsnav deployment: mutual TLS, user/password and access control together, by role.

`make_secure(folder, listen, connect)` writes everything one needs into a folder only its owner can
read: a private CA, the router's certificate (naming the hosts clients connect to), a key and
certificate per role whose common name is the role, a random password per role, and one Zenoh JSON5 file per role that uses them (`router.json5` for
the router, `<role>.json5` for everything else). The router admits a process only when it presents a
certificate signed by the CA (mTLS) and the user and password of the same role; its access control then
lets each role do its own part only (ROLES). `tsnav up --secure` makes such a folder in its state
folder and runs the whole system with it; deploy/secure/ shows the same files for several hosts.

Why the `cryptography` package and not the openssl command: it is a wheel on every platform, while the
openssl binary may be missing, and a test must make its own certificates anywhere.
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import os
import secrets
from dataclasses import dataclass
from pathlib import Path

ROUTER = "router"
CA_DAYS = 825


@dataclass(frozen=True)
class Grant:
    """Messages one role may send (ingress) or receive (egress) on some key expressions."""

    flow: str
    messages: tuple[str, ...]
    keys: tuple[str, ...]


_SERVE = ("declare_queryable", "reply")
_ANY = ("**",)
_LIVE = "tsnav/@live/**"


def _service(name: str, publishes: bool = False) -> tuple[Grant, ...]:
    """A service: serves its own queryables, announces itself under its own name, nothing else."""
    own = (f"tsnav/*/{name}/**",)
    grants = [
        Grant("ingress", _SERVE, own),
        Grant("egress", ("query",), own),
        Grant("ingress", ("liveliness_token",), (f"tsnav/@live/*/{name}/**",)),
    ]
    if publishes:
        # what it publishes, and the subscriptions that make it send (a tap's `**` included: a
        # declaration is passed on only when a rule's keys include it whole)
        grants += [Grant("ingress", ("put", "delete"), own), Grant("egress", ("declare_subscriber",), _ANY)]
    return tuple(grants)


_WATCH = (  # who is alive: `tsnav status`, `tsnav up`, the navigator's client
    Grant("ingress", ("liveliness_query", "declare_liveliness_subscriber"), (_LIVE,)),
    Grant("egress", ("liveliness_token", "reply"), (_LIVE,)),
)
_WORKERS = "tsnav/*/sim/*/info"  # who serves each sim worker: discovery, no ground truth
_FRAMES = "tsnav/*/sim/*/frame"  # a panorama the sim rendered, fetched by its number: what observe sent
_DRIVE = (  # the sim's episode operations; trajectory and geodesic (ground truth) are not among them
    _WORKERS,
    "tsnav/*/sim/*/reset",
    "tsnav/*/sim/*/act",
    "tsnav/*/sim/*/observe",
    _FRAMES,
    "tsnav/*/perception/**",
    "tsnav/*/planner/**",
    "tsnav/*/judge/**",
)
_GROUND_TRUTH = ("tsnav/*/sim/*/trajectory", "tsnav/*/sim/*/geodesic")
_EVENTS = ("tsnav/*/episode/**",)
_PROGRESS = ("tsnav/*/eval/progress",)  # an evaluation's running figures and scored episodes


def _navigator(keys: tuple[str, ...]) -> tuple[Grant, ...]:
    return (
        Grant("ingress", ("query",), keys),
        Grant("egress", ("reply",), keys),
        Grant("ingress", ("put", "delete"), _EVENTS),
        Grant("egress", ("declare_subscriber",), _EVENTS),
        *_WATCH,
    )


# role -> what it may do; a service's role has the service's name
ROLES: dict[str, tuple[Grant, ...]] = {
    # the sim also asks who serves which worker (sim/*/info) before it takes worker ids
    "sim": (
        *_service("sim", publishes=True),
        Grant("ingress", ("query",), (_WORKERS,)),
        Grant("egress", ("reply",), (_WORKERS,)),
    ),
    # perception also fetches each panorama it describes from the sim (nav.perception_fetches)
    "perception": (
        *_service("perception"),
        Grant("ingress", ("query",), (_FRAMES,)),
        Grant("egress", ("reply",), (_FRAMES,)),
    ),
    "planner": _service("planner"),
    "judge": _service("judge"),
    "llm": _service("llm"),
    # drives episodes (reset, act, observe, the three steps) and publishes their events
    "navigator": _navigator(_DRIVE),
    # the navigator's rights and the sim's ground truth, to score (`tsnav eval`, `tsnav nav`), and
    # the run's progress with each scored episode's goal and reference path, once it has ended
    "evaluator": (
        *_navigator(_DRIVE + _GROUND_TRUTH),
        Grant("ingress", ("put",), _PROGRESS),
        Grant("egress", ("declare_subscriber",), _PROGRESS),
    ),
    # reads every publication under any wildcard and who is alive; queries no sim, publishes nothing
    "monitor": (
        Grant("ingress", ("declare_subscriber",), _ANY),
        Grant("egress", ("put", "delete"), ("tsnav/**",)),
        Grant(
            "ingress", ("query",), ("tsnav/*/perception/info", "tsnav/*/planner/info", "tsnav/*/judge/info")
        ),
        Grant(
            "egress", ("reply",), ("tsnav/*/perception/info", "tsnav/*/planner/info", "tsnav/*/judge/info")
        ),
        *_WATCH,
    ),
}
# the dashboard watches as a monitor does, and announces itself like a service
ROLES["dashboard"] = (
    *ROLES["monitor"],
    Grant("ingress", ("liveliness_token",), ("tsnav/@live/*/dashboard/**",)),
)
SERVICE_ROLES = ("sim", "perception", "planner", "judge", "llm")


def user_of(role: str) -> str:
    """The user name a role logs in with: `tsnav-<role>`."""
    return f"tsnav-{role}"


def access_control(roles: dict[str, tuple[Grant, ...]] = ROLES, certificates: bool = True) -> dict:
    """Zenoh's `access_control` section: deny by default; a subject is a role's certificate common name
    AND its user name (a stolen password without the key, or the reverse, matches nothing), or with
    `certificates` false its user name alone (a router without TLS: deploy/acl/)."""
    rules, subjects, policies = [], [], []
    for role, grants in roles.items():
        ids = []
        for k, g in enumerate(grants):
            rid = f"{role}-{k}"
            rules.append(
                {
                    "id": rid,
                    "permission": "allow",
                    "flows": [g.flow],
                    "messages": list(g.messages),
                    "key_exprs": list(g.keys),
                }
            )
            ids.append(rid)
        names = {"cert_common_names": [role]} if certificates else {}
        subjects.append({"id": role, **names, "usernames": [user_of(role)]})
        policies.append({"id": role, "subjects": [role], "rules": ids})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


@dataclass(frozen=True)
class SecureFolder:
    """A folder made by make_secure: the Zenoh file of each role and of the router."""

    path: Path

    def config(self, role: str) -> Path:
        """A role's Zenoh JSON5 file."""
        return self.path / f"{role}.json5"

    @property
    def router(self) -> Path:
        """The router's Zenoh JSON5 file."""
        return self.path / f"{ROUTER}.json5"

    @property
    def ca(self) -> Path:
        """The CA certificate that the router and every role trust."""
        return self.path / "ca.pem"

    def exists(self) -> bool:
        """True if the router's file and every role's file are there."""
        return self.router.is_file() and all(self.config(r).is_file() for r in ROLES)


def _write_private(path: Path, data: bytes | str) -> None:
    """Created at mode 0600 (never readable by others, not even for a moment)."""
    raw = data.encode() if isinstance(data, str) else data
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, raw)
    finally:
        os.close(fd)


def _key():
    from cryptography.hazmat.primitives.asymmetric import ec

    return ec.generate_private_key(ec.SECP256R1())


def _pem_key(key) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
    )


def _cert(subject: str, key, issuer_name, issuer_key, *, ca: bool = False, hosts=(), server: bool = False):
    """A certificate for common name `subject` signed by the issuer (self-signed without `issuer_name`),
    valid CA_DAYS days. A leaf is for client authentication (and server, for the router) and names `hosts`,
    or tsnav-client without them."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    now = datetime.datetime.now(datetime.UTC)
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, subject)])
    builder = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(issuer_name or name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=CA_DAYS))
        .add_extension(x509.BasicConstraints(ca=ca, path_length=None), critical=True)
    )
    if ca:
        usage = dict(key_cert_sign=True, crl_sign=True, digital_signature=False, key_encipherment=False)
    else:
        usage = dict(key_cert_sign=False, crl_sign=False, digital_signature=True, key_encipherment=True)
        eku = [ExtendedKeyUsageOID.CLIENT_AUTH] + ([ExtendedKeyUsageOID.SERVER_AUTH] if server else [])
        builder = builder.add_extension(x509.ExtendedKeyUsage(eku), critical=False)
        alt = [_san(h) for h in hosts] or [x509.DNSName("tsnav-client")]
        builder = builder.add_extension(x509.SubjectAlternativeName(alt), critical=False)
    builder = builder.add_extension(
        x509.KeyUsage(
            content_commitment=False,
            data_encipherment=False,
            key_agreement=False,
            encipher_only=False,
            decipher_only=False,
            **usage,
        ),
        critical=True,
    )
    return builder.sign(issuer_key, hashes.SHA256())


def _san(host: str):
    from cryptography import x509

    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        return x509.DNSName(host)


def _pem_cert(cert) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return cert.public_bytes(serialization.Encoding.PEM)


def router_config(folder: Path, listen: list[str], router_password: str) -> dict:
    """The router's Zenoh configuration: TLS only with mTLS, the roles' passwords, access control."""
    conf = password_router_config(listen, str(folder / "credentials.txt"), router_password)
    conf["transport"]["link"] = {
        "protocols": ["tls"],  # no plain tcp/ link reaches this router
        "tls": {
            "root_ca_certificate": str(folder / "ca.pem"),
            "listen_private_key": str(folder / f"{ROUTER}-key.pem"),
            "listen_certificate": str(folder / f"{ROUTER}.pem"),
            "enable_mtls": True,
        },
    }
    conf["access_control"] = access_control()  # a subject needs its certificate and its password
    return conf


PASSWORD_ACL_HEADER = """\
// The tsnav router with user/password authentication and access control, without TLS: everything is
// denied unless a rule allows it, and each role may do its own part only, on its own keys. A process's
// role is the user it logs in with (deploy/auth/client-usrpwd.json5, one copy per role; the users and
// passwords are in the dictionary file). Off a trusted network use deploy/secure/ (mTLS) instead.
//
// Written by `python -m tsnav.ops.secure --password-acl FILE --listen EP` from the roles of
// tsnav.ops.secure.ROLES, the same rules `tsnav up --secure` and deploy/secure/ enforce: edit those,
// not this file. Zenoh reads access control at start-up only: restart the router after a change.
//
//   python -m tsnav.kernel.router --set bus.zenoh_config=deploy/acl/router-acl.json5 --listen EP
"""


def password_router_config(listen: list[str], credentials: str, router_password: str) -> dict:
    """A router that admits the roles' users by password over plain links, with their access control."""
    return {
        "mode": "router",
        "listen": {"endpoints": listen},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {
            "auth": {
                "usrpwd": {
                    "user": user_of(ROUTER),
                    "password": router_password,
                    "dictionary_file": credentials,
                }
            }
        },
        "access_control": access_control(certificates=False),
    }


def client_config(folder: Path, role: str, password: str, connect: list[str]) -> dict:
    """A role's Zenoh configuration: a client over mTLS to `connect`, with the role's user and password."""
    return {
        "mode": "client",
        "connect": {"endpoints": connect},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {
            "link": {
                "protocols": ["tls"],
                "tls": {
                    "root_ca_certificate": str(folder / "ca.pem"),
                    "connect_private_key": str(folder / f"{role}-key.pem"),
                    "connect_certificate": str(folder / f"{role}.pem"),
                    "enable_mtls": True,
                    "verify_name_on_connect": True,
                },
            },
            "auth": {"usrpwd": {"user": user_of(role), "password": password}},
        },
    }


def tls_endpoints(endpoints: list[str] | tuple[str, ...]) -> list[str]:
    """The same addresses over TLS: `tcp/h:p` becomes `tls/h:p`; a tls/ endpoint stays; others are refused."""
    out = []
    for e in endpoints:
        proto, sep, rest = e.partition("/")
        if not sep or proto not in ("tcp", "tls"):
            raise ValueError(f"a secure router listens on tls/ (or tcp/, made tls/) endpoints, not {e!r}")
        out.append(f"tls/{rest}")
    return out


def host_of(endpoint: str) -> str:
    """`tls/[::1]:7447` -> `::1`, `tls/router.lab:7447` -> `router.lab`."""
    rest = endpoint.partition("/")[2].split("#")[0]
    host = rest.rsplit(":", 1)[0]
    return host[1:-1] if host.startswith("[") else host


def make_secure(folder: str | Path, listen: list[str], connect: list[str] | None = None) -> SecureFolder:
    """Writes the CA, certificates, passwords and Zenoh files of every role into `folder` (mode 0700,
    files 0600). The router listens on the tls/ endpoints `listen`; the others connect to `connect`
    (default: the same), whose hosts the router's certificate names (as do localhost and 127.0.0.1)."""
    connect = list(connect or listen)
    bad = [e for e in [*listen, *connect] if not e.startswith("tls/")]
    if bad or not listen:
        raise ValueError(f"a secure router listens on tls/ endpoints only, not {bad or listen}")
    hosts = tuple(dict.fromkeys(["localhost", "127.0.0.1", *(host_of(e) for e in [*connect, *listen])]))
    hosts = tuple(h for h in hosts if h not in ("0.0.0.0", "::"))
    path = Path(folder)
    path.mkdir(parents=True, exist_ok=True, mode=0o700)
    os.chmod(path, 0o700)
    ca_key = _key()
    ca = _cert("tsnav CA", ca_key, None, ca_key, ca=True)
    _write_private(path / "ca-key.pem", _pem_key(ca_key))
    _write_private(path / "ca.pem", _pem_cert(ca))
    passwords = {role: secrets.token_urlsafe(24) for role in (ROUTER, *ROLES)}
    for role in (ROUTER, *ROLES):
        key = _key()
        cert = _cert(
            role, key, ca.subject, ca_key, hosts=hosts if role == ROUTER else (), server=role == ROUTER
        )
        _write_private(path / f"{role}-key.pem", _pem_key(key))
        _write_private(path / f"{role}.pem", _pem_cert(cert))
    _write_private(path / "credentials.txt", "".join(f"{user_of(r)}:{passwords[r]}\n" for r in ROLES))
    _write_private(
        path / f"{ROUTER}.json5", json.dumps(router_config(path, list(listen), passwords[ROUTER]), indent=2)
    )
    for role in ROLES:
        _write_private(
            path / f"{role}.json5", json.dumps(client_config(path, role, passwords[role], connect), indent=2)
        )
    return SecureFolder(path)


def _running_secure(namespace: str) -> tuple[SecureFolder, dict] | None:
    """The folder and state of the `tsnav up --secure` running on this host for `namespace`, if one runs."""
    from tsnav.ops.launcher import is_tsnav_process, read_state, state_path

    state = read_state(state_path(namespace)) or {}
    folder = state.get("secure")
    if not isinstance(folder, str) or not is_tsnav_process(state.get("pid")):
        return None
    return SecureFolder(Path(folder)), state


def as_role(cfg, role: str):
    """`cfg` for a client of the secure system running on this host in its namespace, logging in as
    `role` (its certificate, user and password, its tls/ endpoints), when one runs and `cfg` names no
    Zenoh file of its own; else `cfg` unchanged."""
    from dataclasses import replace

    running = None if cfg.bus.zenoh_config else _running_secure(cfg.bus.namespace)
    if running is None:
        return cfg
    folder, state = running
    connect = list(cfg.bus.connect)
    if not all(e.startswith("tls/") for e in connect):
        connect = list(state.get("connect") or connect)
    bus = replace(cfg.bus, zenoh_config=str(folder.config(role)), mode="client", connect=tuple(connect))
    return replace(cfg, bus=bus)


def main(argv: list[str] | None = None) -> int:
    """`python -m tsnav.ops.secure FOLDER --listen EP [--connect EP]`: the files of a secure deployment."""
    import argparse
    import sys

    ap = argparse.ArgumentParser(
        prog="python -m tsnav.ops.secure",
        description="Write a CA, a certificate, key and password per role, and each role's Zenoh file "
        "(router.json5, sim.json5, ..., monitor.json5) into FOLDER (mode 0700, files 0600).",
    )
    ap.add_argument("folder", type=Path, help="the folder to write (with --password-acl: the file)")
    ap.add_argument(
        "--listen", action="append", required=True, help="the router's tls/ endpoint (repeatable)"
    )
    ap.add_argument(
        "--connect",
        action="append",
        help="the endpoint the others connect to (default: --listen; repeatable)",
    )
    ap.add_argument(
        "--password-acl",
        action="store_true",
        help="write FOLDER as one file instead: a router config with user/password and the roles' access "
        "control, no TLS (deploy/acl/router-acl.json5)",
    )
    ap.add_argument(
        "--credentials",
        default="deploy/auth/credentials.txt",
        help="with --password-acl: the user:password file the router reads",
    )
    args = ap.parse_args(argv)
    if args.password_acl:
        conf = password_router_config(args.listen, args.credentials, "change-me-router")
        args.folder.write_text(PASSWORD_ACL_HEADER + json.dumps(conf, indent=2) + "\n")
        print(f"wrote {args.folder} (set the router's password and every role's in {args.credentials})")
        return 0
    if args.folder.exists() and any(args.folder.iterdir()):
        print(
            f"error: {args.folder} is not empty: choose a new folder (old secrets are not overwritten)",
            file=sys.stderr,
        )
        return 2
    try:
        made = make_secure(args.folder, args.listen, args.connect)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(
        f"wrote {made.path}: router.json5 and {', '.join(f'{r}.json5' for r in ROLES)} (keep ca-key.pem offline)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
