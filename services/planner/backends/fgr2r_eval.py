"""Evaluate the rules look-forward splitter on FG-R2R val_seen with the official scorer.

Honesty split: val_seen is the only split here, so it is cut deterministically by path:
``int(path_id) % 4 == 0`` is HELD-OUT (about 25 % of paths), every other path is TUNE. Rules are tuned
on TUNE scores only; HELD-OUT is reported, never tuned on.

For each part the script writes the filtered entries (unchanged FG-R2R format) to a temporary file and runs
the official scorer (``fgr2r_score.py``, run as is) twice: once without ``--cmd`` (the naive baseline on the
same subset) and once with ``--cmd "python -m tsnav.services.planner.backends.rules_forward"``.

Landmark recall (computed here, not by the scorer), per instruction: the reference is the set of vocabulary
nouns (see ``vocabulary.py``) found in the lemmatised tokens of the instruction's reference chunks (multi-word
nouns matched on the token sequence, plurals mapped to the singular head); the prediction is the set of head
nouns of the landmarks of all predicted sub-instructions (each landmark's vocabulary noun, colour/adjective
dropped, canonicalised the same way). Recall = |ref ∩ pred| / |ref|, micro-averaged over all reference nouns
(and macro over instructions with at least one reference noun).

Usage: python -m tsnav.services.planner.backends.fgr2r_eval --data FILE --scorer FILE [--part tune|heldout|all]

FG-R2R and its scorer are not shipped with tsnav: ``--data`` is FG-R2R's ``FGR2R_val_seen.json`` and
``--scorer`` its ``fgr2r_score.py``, or set ``$TSNAV_FGR2R_DATA`` and ``$TSNAV_FGR2R_SCORER``.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tsnav.services.planner.backends import rules_forward
from tsnav.services.planner.backends.vocabulary import canonical_nouns_in_tokens

CMD = f"{sys.executable} -m tsnav.services.planner.backends.rules_forward"


def is_heldout(entry: dict) -> bool:
    """The split rule: paths with ``int(path_id) % 4 == 0`` are held out."""
    return int(entry["path_id"]) % 4 == 0


def select(entries: list[dict], part: str) -> list[dict]:
    """The entries of one part: tune, heldout (by ``is_heldout``) or all."""
    if part == "all":
        return list(entries)
    want = part == "heldout"
    return [e for e in entries if is_heldout(e) == want]


def run_scorer(scorer: Path, data: Path, cmd: str | None) -> dict:
    """The official scorer's JSON result on ``data`` (with ``--cmd`` when given); RuntimeError if it fails."""
    args = [sys.executable, str(scorer), str(data)]
    if cmd:
        args += ["--cmd", cmd]
    r = subprocess.run(args, capture_output=True, text=True, timeout=600, check=False)
    if r.returncode:
        raise RuntimeError(f"scorer failed: {(r.stderr or r.stdout)[-500:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def score_part(entries: list[dict], scorer: Path, cmd: str | None = CMD) -> tuple[dict, dict]:
    """(naive, rules) scorer results on the given entries."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "subset.json"
        path.write_text(json.dumps(entries))
        naive = run_scorer(scorer, path, None)
        rules = run_scorer(scorer, path, cmd)
    return naive, rules


def pairs_of(entries: list[dict]) -> list[tuple[str, list[list[str]]]]:
    """(instruction, reference chunks) for every instruction of the entries."""
    out = []
    for e in entries:
        for ins, sub in zip(e["instructions"], ast.literal_eval(e["new_instructions"]), strict=False):
            out.append((ins, sub))
    return out


def landmark_recall(entries: list[dict]) -> dict:
    """Micro and macro recall of the splitter's landmark nouns against the reference nouns, with counts."""
    found = total = 0
    per: list[float] = []
    for ins, sub in pairs_of(entries):
        ref = set()
        for chunk in sub:
            ref |= set(canonical_nouns_in_tokens(chunk))
        if not ref:
            continue
        pred = set()
        for s in rules_forward.split_instruction(ins.replace("\n", " ")):
            for lm in s.landmarks:
                pred |= set(canonical_nouns_in_tokens(lm.lower().split()))
        hit = len(ref & pred)
        found += hit
        total += len(ref)
        per.append(hit / len(ref))
    return {
        "micro_recall": found / max(1, total),
        "macro_recall": sum(per) / max(1, len(per)),
        "ref_nouns": total,
        "instructions_with_ref": len(per),
    }


def main(argv: list[str] | None = None) -> None:
    """Scores one part with the naive baseline and the rules splitter and prints the JSON report."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--data", type=Path, default=os.environ.get("TSNAV_FGR2R_DATA"), help="FGR2R_val_seen.json"
    )
    ap.add_argument(
        "--scorer", type=Path, default=os.environ.get("TSNAV_FGR2R_SCORER"), help="fgr2r_score.py"
    )
    ap.add_argument("--part", choices=["tune", "heldout", "all"], default="tune")
    args = ap.parse_args(argv)
    for name in ("data", "scorer"):
        path = getattr(args, name)
        if path is None:
            ap.error(f"--{name} is needed (or $TSNAV_FGR2R_{name.upper()}): FG-R2R is not shipped with tsnav")
        if not Path(path).is_file():
            ap.error(f"--{name} {path}: no such file")
    entries = json.loads(args.data.read_text())
    sub = select(entries, args.part)
    t0 = time.perf_counter()
    naive, rules = score_part(sub, args.scorer)
    wall = time.perf_counter() - t0
    report = {
        "part": args.part,
        "rule": "heldout iff int(path_id) % 4 == 0",
        "paths": len(sub),
        "naive": naive,
        "rules": rules,
        "landmarks": landmark_recall(sub),
        "scoring_wall_s": round(wall, 2),
    }
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
