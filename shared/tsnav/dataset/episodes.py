"""Benchmark episodes in the spirit of R2R-CE, and the versioned split files that hold them.

An episode is what the evaluator knows: start pose, goal, reference path, geodesic distance, and
the instruction. The navigator sees only the instruction and its own observations (the information
boundary of docs/ARCHITECTURE.md); goal and reference path never leave the episode spec and the scorer.
Positions are house-frame metres (x, y); headings radians anticlockwise from +x.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import os
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path

from tsnav.kernel.errors import UserError

DATASET_NAME = "tsnav-r2r"
DATASET_VERSION = "1.0"
SPLITS = (
    "train",
    "val_seen",
    "val_unseen",
    "test",
    "rxr_val_seen",
    "rxr_val_unseen",
    "dev_unseen",
    "human_dev",
    "reworded_dev",
)
# Splits whose instructions people wrote for paths of generated splits (shared/tsnav/dataset/human.py): they are
# assembled from their annotation files, not generated from seeds, so `tsnav dataset build` skips them.
HUMAN_SPLITS = ("human_dev", "reworded_dev")
GENERATED_SPLITS = tuple(s for s in SPLITS if s not in HUMAN_SPLITS)


@dataclass(frozen=True)
class Episode:
    episode_id: str
    split: str
    scene: int  # house seed
    start_position: tuple[float, float]
    start_heading: float
    goal_position: tuple[float, float]
    geodesic_distance: float
    reference_path: tuple[tuple[float, float], ...]  # dense, about 0.25 m apart, along the nav graph
    instruction: str
    style: str  # "r2r" or "rxr"
    family: str  # the speaker's phrasing family ("human" for a human-written instruction)
    route: tuple[int, ...]  # nav-graph node ids of the reference path
    source_episode: str | None = None  # a human split's episode: the generated episode whose path it is

    def to_dict(self) -> dict:
        """The episode as a split file record: coordinates rounded, `source_episode` only where set."""
        d = asdict(self)
        if self.source_episode is None:  # generated splits keep their exact bytes
            del d["source_episode"]
        d["start_position"] = [round(v, 4) for v in self.start_position]
        d["goal_position"] = [round(v, 4) for v in self.goal_position]
        d["reference_path"] = [[round(x, 3), round(y, 3)] for x, y in self.reference_path]
        d["route"] = list(self.route)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Episode:
        """An episode from its split file record (to_dict's inverse)."""
        return cls(
            episode_id=str(d["episode_id"]),
            split=str(d["split"]),
            scene=int(d["scene"]),
            start_position=tuple(float(v) for v in d["start_position"]),
            start_heading=float(d["start_heading"]),
            goal_position=tuple(float(v) for v in d["goal_position"]),
            geodesic_distance=float(d["geodesic_distance"]),
            reference_path=tuple((float(x), float(y)) for x, y in d["reference_path"]),
            instruction=str(d["instruction"]),
            style=str(d["style"]),
            family=str(d["family"]),
            route=tuple(int(v) for v in d["route"]),
            source_episode=None if d.get("source_episode") is None else str(d["source_episode"]),
        )


def data_root() -> Path:
    """Where split files live: $TSNAV_DATA if set, else the copy shipped inside the package."""
    env = os.environ.get("TSNAV_DATA")
    if env:
        return Path(env)
    return Path(str(resources.files("tsnav.dataset") / "data" / f"v{DATASET_VERSION}"))


def split_path(split: str, root: Path | None = None) -> Path:
    """The split's file, `<split>.json.gz` under `root` (default: data_root())."""
    return (root or data_root()) / f"{split}.json.gz"


def encode_split(split: str, episodes: list[Episode], generator_version: str) -> bytes:
    """The canonical bytes of a split file: sorted keys, fixed gzip header, so builds are byte-identical."""
    doc = {
        "dataset": DATASET_NAME,
        "version": DATASET_VERSION,
        "split": split,
        "house_generator": generator_version,
        "episodes": [e.to_dict() for e in episodes],
    }
    raw = json.dumps(doc, sort_keys=True, separators=(",", ":")).encode()
    return gzip.compress(raw, compresslevel=9, mtime=0)


def dataset_id(split: str, root: Path | None = None) -> str:
    """Names exactly which file a result was measured on: name, version and a content digest."""
    digest = hashlib.sha256(split_path(split, root).read_bytes()).hexdigest()[:12]
    return f"{DATASET_NAME}-{DATASET_VERSION}/{split}@{digest}"


def load_split(split: str, root: Path | None = None) -> list[Episode]:
    """All episodes of a split; a clear error for an unknown split or a missing/corrupt file."""
    if split not in SPLITS:
        raise UserError(f"unknown split {split!r}; the splits are {', '.join(SPLITS)}")
    path = split_path(split, root)
    if not path.exists():
        raise UserError(f"split file {path} is missing; run `tsnav dataset build` to generate it")
    try:
        doc = json.loads(gzip.decompress(path.read_bytes()))
        return [Episode.from_dict(e) for e in doc["episodes"]]
    except (OSError, EOFError, ValueError, KeyError, TypeError) as exc:
        raise UserError(f"split file {path} is unreadable or malformed: {exc}") from exc


def read_ids(path: Path) -> list[str]:
    """Episode ids from a text file, one per line; blank lines and `#` comments are ignored."""
    try:
        lines = Path(path).read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"cannot read episode ids from {path}: {exc}") from exc
    ids = [line.split("#", 1)[0].strip() for line in lines]
    ids = [i for i in ids if i]
    if not ids:
        raise UserError(f"{path} lists no episode ids (one per line)")
    return ids


def select_episodes(episodes: list[Episode], ids: list[str], split: str) -> list[Episode]:
    """The episodes with these ids, in the order given; an id the split lacks, or one given twice, is an
    error (a typo must not quietly shrink an evaluation)."""
    by_id = {e.episode_id: e for e in episodes}
    missing = [i for i in ids if i not in by_id]
    if missing:
        more = f" and {len(missing) - 3} more" if len(missing) > 3 else ""
        raise UserError(f"split {split} has no episode {', '.join(map(repr, missing[:3]))}{more}")
    twice = sorted({i for i in ids if ids.count(i) > 1})
    if twice:
        raise UserError(f"episode {twice[0]!r} is listed more than once")
    return [by_id[i] for i in ids]


def find_episode(ref: str, root: Path | None = None) -> Episode:
    """An episode from "SPLIT:ID", where ID is the episode id or its index in the split."""
    split, sep, key = ref.partition(":")
    if not sep or not key:
        raise UserError(f"episode {ref!r} must be SPLIT:ID, e.g. val_unseen:val_unseen_0007 or val_unseen:7")
    episodes = load_split(split, root)
    for e in episodes:
        if e.episode_id == key:
            return e
    if key.isdigit() and int(key) < len(episodes):
        return episodes[int(key)]
    raise UserError(f"split {split} has no episode {key!r} ({len(episodes)} episodes)")
