"""Splits of human-written instructions for paths of the generated splits (`human_dev`, `reworded_dev`).

For `human_dev` a person looked at each source episode's map and first-person panoramas
(scripts/annotate_views.py, which never shows the speaker's instruction) and wrote an instruction for
its path; for `reworded_dev` a person reworded the source's speaker instruction in another voice, so
that only the phrasing differs (docs/DATASET.md). The annotation
file `annotations/<split>.jsonl` holds one JSON object per line: `source_episode` (an id of `train`
or `val_seen`), `instruction`, and the annotator's `styles` and `note` (what was seen and decided),
which are the record of how it was written and do not go into the split file.

The split file keeps each source episode's scene, start pose, goal, reference path, geodesic distance
and route, numbers the episodes `<split>_0000`…, records `source_episode`, and sets `family` to
"human". Assembling is deterministic, so `tsnav dataset build --split human_dev --check` proves the
shipped file is exactly the annotations over the current source splits.
"""

from __future__ import annotations

import json
from dataclasses import replace
from importlib import resources
from pathlib import Path

from tsnav.dataset.episodes import HUMAN_SPLITS, Episode, load_split
from tsnav.kernel.errors import UserError

SOURCE_SPLITS = ("train", "val_seen")  # the splits one may tune on, so their paths may be annotated
HUMAN_FAMILY = "human"


def annotations_path(split: str) -> Path:
    """The annotation file shipped for a human split: `annotations/<split>.jsonl` in the package."""
    return Path(str(resources.files("tsnav.dataset") / "annotations" / f"{split}.jsonl"))


def read_annotations(split: str, path: Path | None = None) -> list[dict]:
    """The annotation records of a human split, checked: each names a source episode once and has an
    instruction."""
    if split not in HUMAN_SPLITS:
        raise UserError(f"{split!r} is not a human-written split ({', '.join(HUMAN_SPLITS)})")
    path = path or annotations_path(split)
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise UserError(f"cannot read the annotations of {split} ({path}): {exc}") from exc
    records, seen = [], set()
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
            source, text = str(rec["source_episode"]), str(rec["instruction"]).strip()
        except (ValueError, KeyError, TypeError) as exc:
            raise UserError(f"{path}:{n}: not an annotation record ({exc})") from exc
        if source in seen:
            raise UserError(f"{path}:{n}: {source} is annotated twice")
        if not text:
            raise UserError(f"{path}:{n}: the instruction for {source} is empty")
        seen.add(source)
        records.append({**rec, "source_episode": source, "instruction": text})
    return records


def source_split(episode_id: str) -> str:
    """The split an episode id belongs to: "val_seen_0004" -> "val_seen"."""
    split = episode_id.rpartition("_")[0]
    if split not in SOURCE_SPLITS:
        raise UserError(f"source episode {episode_id!r} is not from {' or '.join(SOURCE_SPLITS)}")
    return split


def assemble(split: str, annotations: list[dict], root: Path | None = None) -> list[Episode]:
    """The human split's episodes: each source episode with its new id and the written instruction."""
    sources: dict[str, dict[str, Episode]] = {}
    out = []
    for k, rec in enumerate(annotations):
        sid = rec["source_episode"]
        name = source_split(sid)
        if name not in sources:
            sources[name] = {e.episode_id: e for e in load_split(name, root)}
        src = sources[name].get(sid)
        if src is None:
            raise UserError(f"source episode {sid!r} is not in split {name}")
        out.append(
            replace(
                src,
                episode_id=f"{split}_{k:04d}",
                split=split,
                instruction=rec["instruction"],
                family=HUMAN_FAMILY,
                source_episode=sid,
            )
        )
    return out


def build_human_split(split: str, root: Path | None = None) -> list[Episode]:
    """A human split's episodes, assembled from its shipped annotations and their source splits."""
    return assemble(split, read_annotations(split), root)


def source_ids(episodes: list[Episode]) -> dict[str, list[str]]:
    """The source episode ids of a human split's episodes, per source split, in the split's order."""
    out: dict[str, list[str]] = {}
    for e in episodes:
        if e.source_episode is None:
            raise UserError(f"{e.episode_id} has no source episode")
        out.setdefault(source_split(e.source_episode), []).append(e.source_episode)
    return out
