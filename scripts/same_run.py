"""Whether two run folders hold the same results, timing aside: the safety net for a change that must
not alter behaviour (a refactor, a dependency bump).

    python scripts/same_run.py runs/before runs/after

Compares every episode record (episodes.jsonl) and every episode's event log (logs/<id>.jsonl) field by
field, ignoring what differs between two runs of the same code: the clock (`t`, `wall_s`,
`latency_ms`) and which sim worker ran the episode (`worker`, with --parallel). Prints each difference
with its place and exits 1 if there is any, 0 if the runs agree. `--ignore-event TYPE` (repeatable)
leaves out an event type one of the runs' code did not publish yet (`start`, `candidates`).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

IGNORED = frozenset({"t", "wall_s", "latency_ms", "worker"})


def records(path: Path) -> dict[str, dict[str, Any]]:
    """episodes.jsonl -> {episode id: record}; the last record of an id wins, as --resume reads it."""
    out: dict[str, dict[str, Any]] = {}
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as exc:
            raise SystemExit(f"{path}:{n}: not JSON ({exc.msg})") from None
        out[record["episode_id"]] = record
    return out


def events(path: Path, ignored: frozenset[str] = frozenset()) -> list[Any]:
    """An episode's event log, one event a line, without the `ignored` types; a missing log is empty."""
    if not path.exists():
        return []
    out = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return [e for e in out if e.get("type") not in ignored]


def differences(a: Any, b: Any, where: str) -> Iterator[str]:
    """Each place where `a` and `b` differ, ignored keys skipped at every depth."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if key in IGNORED:
                continue
            if key not in a or key not in b:
                yield f"{where}.{key}: only in {'the second' if key not in a else 'the first'} run"
            else:
                yield from differences(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            yield f"{where}: {len(a)} items against {len(b)}"
        for k, (x, y) in enumerate(zip(a, b, strict=False)):  # a length difference is said above
            yield from differences(x, y, f"{where}[{k}]")
    elif a != b:
        yield f"{where}: {a!r} against {b!r}"


def compare(first: Path, second: Path, ignored: frozenset[str] = frozenset()) -> list[str]:
    """Every difference between the two run folders' records and event logs (`ignored` event types
    left out)."""
    ra, rb = records(first / "episodes.jsonl"), records(second / "episodes.jsonl")
    found = [f"{i}: recorded only in {first if i in ra else second}" for i in sorted(set(ra) ^ set(rb))]
    for i in sorted(set(ra) & set(rb)):
        found += differences(ra[i], rb[i], i)
        log = Path("logs") / f"{i}.jsonl"
        found += differences(events(first / log, ignored), events(second / log, ignored), f"{i} log")
    return found


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("first", type=Path, help="a run folder (tsnav eval --out)")
    parser.add_argument("second", type=Path, help="the run folder to compare it with")
    parser.add_argument(
        "--ignore-event", action="append", default=[], metavar="TYPE", help="an event type to leave out"
    )
    args = parser.parse_args(argv)
    for folder in (args.first, args.second):
        if not (folder / "episodes.jsonl").is_file():
            parser.error(f"{folder} is not a run folder: it has no episodes.jsonl")
    found = compare(args.first, args.second, frozenset(args.ignore_event))
    for line in found:
        print(line)
    n = len(records(args.first / "episodes.jsonl"))
    print(f"{'differ' if found else 'the same'}: {n} episodes, {len(found)} differences", file=sys.stderr)
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
