"""`tsnav bench all`: every benchmark, one after another, each as its own `tsnav bench …` process (one
that fails is reported and the others still run), with settings that fit the suite in about 15
minutes on a two-core machine; each writes its JSON into one folder, and the suite says how long each
took. The figures themselves are each benchmark's own: ratios against a baseline of the same run.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

# name -> the options it runs with in the suite (smaller than each command's defaults where they are long)
SUITE: dict[str, list[str]] = {
    "sim": ["--rounds", "15"],
    "fabric": ["--rounds", "20"],
    "waypoints": ["--per-house", "5"],
    "step": ["--episodes", "3"],
    "dashboard": ["--episodes", "4", "--rounds", "2"],
    "scale": [],  # its defaults (6 episodes a point, 8 points): about two minutes on two cores
    "llm": ["--concurrency", "1,2", "--episodes", "2"],
}


@dataclass
class Ran:
    """One benchmark of the suite: how it ended and how long it took."""

    name: str
    code: int | None  # None: not run (what it needs is not installed)
    seconds: float
    note: str = ""


def run_suite(out: Path, say: Callable[[str], None] = lambda _: None) -> list[Ran]:
    """Runs SUITE into `out` (NAME.json each); what happened to each."""
    out.mkdir(parents=True, exist_ok=True)
    done: list[Ran] = []
    for name, args in SUITE.items():
        if name == "llm" and importlib.util.find_spec("llama_cpp") is None:
            done.append(Ran(name, None, 0.0, 'needs the llm extra (pip install -e ".[llm]")'))
            continue
        say(f"bench {name} {' '.join(args)}")
        t0 = time.monotonic()
        log = out / f"{name}.log"
        with log.open("w") as f:
            proc = subprocess.run(
                [sys.executable, "-m", "tsnav", "bench", name, *args, "--json", str(out / f"{name}.json")],
                stdout=f,
                stderr=subprocess.STDOUT,
            )
        note = "" if proc.returncode == 0 else f"failed: see {log}"
        done.append(Ran(name, proc.returncode, time.monotonic() - t0, note))
    return done
