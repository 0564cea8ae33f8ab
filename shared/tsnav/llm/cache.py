"""A response cache for model calls, so a run can be recorded once and replayed exactly, offline.

A call is keyed by the SHA-256 of (backend name, model, prompt id, the exact messages, and the request's
settings that shape the answer: the structured-output format, the token limit, the temperature), so an
edited prompt template (a new prompt id) or any change in what the model was shown or asked for never
replays an answer recorded for something else. Modes:
- ``off``: call through, store nothing;
- ``record``: call through and append the response to the store (the latest record of a key wins);
- ``replay``: answer only from the store; a miss raises CacheMiss naming the key and never calls.

The store is a directory of JSON-lines files, one per backend and model, append-only and flushed after
every record, so a crashed run keeps what it recorded and a store can be reopened at any time (a torn
last line is skipped).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

log = logging.getLogger("tsnav.llm.cache")

MODES = ("off", "record", "replay")


class CacheMiss(LookupError):
    """A replayed call that was never recorded (a LookupError, so a replay never falls back silently)."""

    def __init__(self, key: str, backend: str, model: str, prompt_id: str, path: Path):
        self.key = key
        super().__init__(
            f"no recorded response for key {key} (backend {backend!r}, model {model!r}, prompt {prompt_id!r}) "
            f"in {path}; record it first with mode 'record'"
        )


def cache_key(
    backend: str,
    model: str,
    prompt_id: str,
    messages: list[dict[str, Any]],
    settings: dict[str, Any] | None = None,
) -> str:
    """The SHA-256 hex digest of the call's canonical JSON: backend, model, prompt id, messages, settings."""
    request = {"backend": backend, "model": model, "prompt": prompt_id, "messages": messages}
    if settings:
        request["settings"] = settings
    payload = json.dumps(
        request,
        sort_keys=True,
        ensure_ascii=False,
        separators=(",", ":"),
    )
    return hashlib.sha256(payload.encode()).hexdigest()


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "_"


class ResponseCache:
    """Records and replays raw model responses (any JSON-serialisable map, e.g. text and token usage)."""

    def __init__(self, directory: str | os.PathLike, mode: str = "record"):
        if mode not in MODES:
            raise ValueError(f"unknown cache mode {mode!r} ({', '.join(MODES)})")
        self.directory = Path(directory)
        self.mode = mode
        self.hits = 0
        self.misses = 0
        self._tables: dict[Path, dict[str, dict[str, Any]]] = {}
        self._lock = threading.RLock()  # a service answers several requests at once

    def path(self, backend: str, model: str) -> Path:
        """The JSON-lines file holding this backend's and model's records."""
        return self.directory / f"{_safe(backend)}__{_safe(model)}.jsonl"

    def _table(self, path: Path) -> dict[str, dict[str, Any]]:
        with self._lock:
            return self._load(path)

    def _load(self, path: Path) -> dict[str, dict[str, Any]]:
        """The records of one store file, read once and then kept; unreadable lines are skipped with a
        warning and the latest record of a key wins. Callers hold the lock."""
        table = self._tables.get(path)
        if table is None:
            table = {}
            bad = 0
            if path.exists():
                with path.open(encoding="utf-8", errors="replace") as f:  # a corrupt byte spoils one line
                    for line in f:
                        try:
                            rec = json.loads(line)
                        except json.JSONDecodeError:  # a torn last line from a crashed run, or garbage
                            bad += bool(line.strip())
                            continue
                        if isinstance(rec, dict) and isinstance(rec.get("key"), str):
                            table[rec["key"]] = rec.get("response")
                        else:
                            bad += 1
            if bad:
                log.warning(
                    "response cache %s: skipped %d unreadable line(s); they are asked again", path, bad
                )
            self._tables[path] = table
        return table

    def lookup(
        self,
        backend: str,
        model: str,
        prompt_id: str,
        messages: list[dict[str, Any]],
        settings: dict[str, Any] | None = None,
    ):
        """The stored response for this call, or None."""
        key = cache_key(backend, model, prompt_id, messages, settings)
        return self._table(self.path(backend, model)).get(key)

    def store(
        self,
        backend: str,
        model: str,
        prompt_id: str,
        messages: list[dict[str, Any]],
        response: Any,
        settings: dict[str, Any] | None = None,
    ) -> str:
        """Appends the response to the store (flushed and synced to disk) and returns its key."""
        key = cache_key(backend, model, prompt_id, messages, settings)
        path = self.path(backend, model)
        line = json.dumps(
            {"key": key, "backend": backend, "model": model, "prompt": prompt_id, "response": response},
            ensure_ascii=False,
        )
        with self._lock:
            table = self._load(path)
            path.parent.mkdir(parents=True, exist_ok=True)
            with path.open("a", encoding="utf-8") as f:
                f.write(line + "\n")
                f.flush()
                os.fsync(f.fileno())
            table[key] = response
        return key

    def fetch(
        self,
        backend: str,
        model: str,
        prompt_id: str,
        messages: list[dict[str, Any]],
        call: Callable[[], Any],
        settings: dict[str, Any] | None = None,
    ) -> Any:
        """The response for this call: from ``call()`` (off, record) or from the store (replay)."""
        if self.mode == "off":
            return call()
        if self.mode == "replay":
            key = cache_key(backend, model, prompt_id, messages, settings)
            table = self._table(self.path(backend, model))
            if key not in table:
                self.misses += 1
                raise CacheMiss(key, backend, model, prompt_id, self.path(backend, model))
            self.hits += 1
            return table[key]
        response = call()
        self.store(backend, model, prompt_id, messages, response, settings)
        return response
