"""One configuration system for every process: defaults < TOML file < environment < command line.

- The file: `--config FILE`, else `$TSNAV_CONFIG`, else none (the embedded defaults).
- The environment: `TSNAV__SECTION__KEY=value` (double underscores between levels, any case), the
  value read as TOML when it parses (`7`, `true`, `["tcp/host:7447"]`), else as a plain string.
- The command line: `--set section.key=value` and each command's own flags, applied last.
Unknown keys and values of the wrong type are errors that name the key and where it came from.
`tsnav config show` prints the effective configuration; docs/CONFIGURATION.md lists every key.
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from tsnav.kernel.errors import UserError
from tsnav.kernel.fields import setting

ENV_PREFIX = "TSNAV__"
SECTION_GROUP = "tsnav.config"  # entry points: section name -> its dataclass (pyproject.toml)
# the order `tsnav config show` and docs/CONFIGURATION.md print the sections in (installed metadata keeps
# none); a section not named here follows them, by name
SECTION_ORDER = ("sim", "perception", "planner", "judge", "llm", "nav", "eval")


class ConfigError(UserError):
    """A configuration key or value that cannot be used."""


@dataclass(frozen=True)
class BusConfig:
    namespace: str = setting("isolates one system from others on the same Zenoh network", default="default")
    mode: str = setting("how services open their session: peer or client", default="peer")
    connect: tuple[str, ...] = setting(
        "endpoints to connect to (the router)", default=("tcp/127.0.0.1:7447",)
    )
    listen: tuple[str, ...] = setting(
        "endpoints a peer listens on for direct links to other peers (loopback: same-host peers only)",
        default=("tcp/127.0.0.1:0",),
    )
    router_listen: tuple[str, ...] = setting(
        "endpoints `tsnav up` starts its router on", default=("tcp/127.0.0.1:7447",)
    )
    zenoh_config: str = setting(
        "a Zenoh JSON5 file applied first (TLS, user/password); empty for none", default=""
    )
    timeout_s: float = setting("how long a request waits for its reply", default=10.0)
    wedged_after_s: float = setting(
        "a service whose handler is still running this long after its client gave up is stuck, not slow: "
        "it exits (code 70) so that `tsnav up` restarts it; 0: never",
        default=120.0,
    )
    shared_memory: bool = setting(
        "use shared memory between processes on one host: Zenoh's, and /dev/shm for a sim frame's reply",
        default=True,
    )


@dataclass(frozen=True)
class UpConfig:
    services: tuple[str, ...] = setting(
        "services `tsnav up` starts (router always)", default=("sim", "perception", "planner", "judge")
    )
    restart_limit: int = setting("restarts of a service that keeps dying before `up` gives it up", default=3)
    ready_timeout_s: float = setting("how long `up` waits for a service's liveliness token", default=60.0)
    watchdog_s: float = setting(
        "a service whose process lives but whose liveliness token has been gone this long (frozen, or cut "
        "off from the router) is killed and restarted; 0: never",
        default=15.0,
    )


def _sections() -> list[tuple[str, type]]:
    """The configuration's sections: [bus], those the installed services and stages declare (the
    `tsnav.kernel.config` entry points), then [up]. The kernel imports no service."""
    found = {ep.name: ep for ep in entry_points(group=SECTION_GROUP)}
    order = [n for n in SECTION_ORDER if n in found] + sorted(set(found) - set(SECTION_ORDER))
    declared = [(name, found[name].load()) for name in order]
    if not declared:
        raise ImportError(
            f"no {SECTION_GROUP!r} entry points: tsnav is not installed (pip install -e .), so its "
            "services' configuration sections cannot be found"
        )
    return [("bus", BusConfig), *declared, ("up", UpConfig)]


# one frozen dataclass with a field per section: cfg.bus, cfg.sim, cfg.nav, ...
TsnavConfig = dataclasses.make_dataclass(
    "TsnavConfig",
    [(name, cls, field(default_factory=cls)) for name, cls in _sections()],
    frozen=True,
)
TsnavConfig.__module__ = __name__  # pickles and reprs as tsnav.kernel.config.TsnavConfig


def _coerce(value: Any, kind: Any, where: str) -> Any:
    """`value` checked against its annotated type: tables built as dataclasses or dicts, lists (or a lone
    string) as tuples, an int taken as a float; a mismatch is a ConfigError naming `where`."""
    origin = typing.get_origin(kind)
    if dataclasses.is_dataclass(kind):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where} must be a table, not {type(value).__name__}")
        return build(kind, value, where)
    if origin is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where} must be a table, not {type(value).__name__}")
        _, item = typing.get_args(kind)
        return {str(k): _coerce(v, item, f"{where}.{k}") for k, v in value.items()}
    if origin is tuple:
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where} must be a list, not {type(value).__name__}")
        (item,) = {a for a in typing.get_args(kind) if a is not Ellipsis}
        return tuple(_coerce(v, item, f"{where}[{i}]") for i, v in enumerate(value))
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if kind in (int, float) and isinstance(value, bool):
        raise ConfigError(f"{where} must be {kind.__name__}, not a boolean")
    if not isinstance(value, kind):
        raise ConfigError(f"{where} must be {kind.__name__}, not {type(value).__name__} ({value!r})")
    return value


def build(cls: type, data: Mapping[str, Any], where: str = "config") -> Any:
    """A (nested) config dataclass from a mapping, refusing unknown keys and wrong types."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(sorted(names))})")
    return cls(**{k: _coerce(v, hints[k], f"{where}.{k}") for k, v in data.items()})


def _merge(base: dict, extra: Mapping) -> dict:
    out = dict(base)
    for k, v in extra.items():
        out[k] = _merge(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k), Mapping) else v
    return out


def _set_path(tree: dict, path: list[str], value: Any) -> None:
    for part in path[:-1]:
        tree = tree.setdefault(part, {})
    tree[path[-1]] = value


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def as_dict(cfg: Any) -> dict:
    """A configuration dataclass as nested plain dicts, one per section."""
    return {
        f.name: as_dict(getattr(cfg, f.name))
        if dataclasses.is_dataclass(getattr(cfg, f.name))
        else getattr(cfg, f.name)
        for f in dataclasses.fields(cfg)
    }


def load(
    path: str | Path | None = None,
    overrides: Iterable[str] = (),
    env: Mapping[str, str] | None = None,
    flags: Mapping[str, Any] | None = None,
) -> TsnavConfig:
    """The effective configuration: defaults, then the file, the environment, `--set` overrides, flags.

    `flags` maps dotted keys to values from a command's own options (None values are ignored).
    """
    env = os.environ if env is None else env
    tree: dict = {}
    path = path or env.get("TSNAV_CONFIG") or None
    if path:
        p = Path(path)
        try:
            tree = tomllib.loads(p.read_text())
        except OSError as exc:
            raise ConfigError(f"cannot read config file {p}: {exc.strerror or exc}") from exc
        except UnicodeDecodeError as exc:
            raise ConfigError(
                f"config file {p} is not text (not UTF-8 at byte {exc.start}): not a TOML file"
            ) from exc
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"config file {p} is not valid TOML: {exc}") from exc
    layer: dict = {}
    given = [f"file {path}" if path else ""]  # where the values came from, for an error's message
    for name, value in env.items():
        if name.upper().startswith(ENV_PREFIX):
            _set_path(layer, name[len(ENV_PREFIX) :].lower().split("__"), _parse_value(value))
            given.append(f"${name}")
    overrides = list(overrides)
    given += [f"--set {item}" for item in overrides]
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r} must be section.key=value")
        _set_path(layer, key.strip().split("."), _parse_value(value.strip()))
    for key, value in (flags or {}).items():
        if value is not None:
            _set_path(layer, key.split("."), list(value) if isinstance(value, tuple) else value)
            given.append(f"the option for {key}")
    try:
        cfg = build(TsnavConfig, _merge(tree, layer), "config")
        cfg.llm.check()
    except (ConfigError, ValueError) as exc:
        raise ConfigError(f"{exc} (from {', '.join(g for g in given if g) or 'the defaults'})") from exc
    return cfg


def to_toml(cfg: Any) -> str:
    """The configuration as TOML, each key with its help text as a comment."""
    lines: list[str] = []

    def value(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, tuple | list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{value(k)} = {value(x)}" for k, x in v.items()) + "}"
        return repr(v)

    def section(obj: Any, name: str) -> None:
        """Appends a table of the plain fields of `obj`, each after its help text, then a table per nested
        section."""
        scalars = [f for f in dataclasses.fields(obj) if not dataclasses.is_dataclass(getattr(obj, f.name))]
        if scalars:
            lines.append(f"[{name}]")
            for f in scalars:
                note = f.metadata.get("help")
                if note:
                    lines.append(f"# {note}")
                lines.append(f"{f.name} = {value(getattr(obj, f.name))}")
            lines.append("")
        for f in dataclasses.fields(obj):
            sub = getattr(obj, f.name)
            if dataclasses.is_dataclass(sub):
                section(sub, f"{name}.{f.name}" if name else f.name)

    section(cfg, "")
    return "\n".join(lines).strip() + "\n"
