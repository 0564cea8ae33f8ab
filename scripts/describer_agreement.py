"""How close the pixels-only `segmenter` describer comes to `semantic`'s text, direction by direction.

Renders panoramas at nav-graph nodes of the given houses (by default the train houses no perception
model is fitted on, 1036-1039), describes the 12 view-centre directions of each with both describers,
and scores the segmenter against `semantic` (the reference, since it reads the simulator's labels):
the agent's room, the room a direction leads into (accuracy, recall and precision of named doorways),
and the object categories named (recall, precision, F1; colour words ignored), and the same for objects
within 2 m alone, the ones a stop rests on (a counterpart may lie up to 1 m further off). With
`--near`, also the object groups the segmenter names within 2 m: how far off their distances are, the share
that are phantoms (no object of their category within 3 m in `semantic`'s), and how well a group's
mean class probability tells the phantoms from the rest (AUC).

    MUJOCO_GL=egl python scripts/describer_agreement.py --houses 1036-1039 --per-house 15
    MUJOCO_GL=egl python scripts/describer_agreement.py --weights runs/seg2/segmenter.pt
    MUJOCO_GL=egl python scripts/describer_agreement.py --houses 1036-1039 --per-house 20 --near
    MUJOCO_GL=egl python scripts/describer_agreement.py --near --no-groups   # without the group reader
    MUJOCO_GL=egl python scripts/describer_agreement.py --near --multisample 4   # 4 samples per pixel
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import Counter
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import replace

import numpy as np

from tsnav.services.perception import segmenter as S
from tsnav.services.perception.describe import MAX_OBJECTS, SeenObject, describe
from tsnav.training import segmenter as SF
from tsnav.training.group_reader import view_centres

Described = tuple[str, list[SeenObject], str | None, str | None]  # describe()'s (text, seen, here, leads)


def category(name: str) -> str:
    """An object's name without its colour word ("white refrigerator" -> "refrigerator")."""
    first, _, rest = name.partition(" ")
    return rest if rest and first in S.COLOUR_WORDS else name


NEAR = 2.0  # metres: objects this close decide a stop ("the bed is within 2 m")
SLACK = 1.0  # metres a near object's counterpart may lie further off and still count
FAR = 5.0  # metres: a group's distance is compared with its category's nearest reference object up to here


def _near_hits(objects: list[SeenObject], others: list[SeenObject]) -> tuple[int, int]:
    """(objects within NEAR, those with a same-category counterpart within NEAR + SLACK)."""
    near = [o for o in objects if o.distance <= NEAR]
    kinds = {category(o.name) for o in others if o.distance <= NEAR + SLACK}
    return len(near), sum(category(o.name) in kinds for o in near)


def agreement(pairs: Iterable[tuple[Described, Described]]) -> dict[str, float]:
    """Scores of (reference, candidate) descriptions of the same directions."""
    n = Counter()
    for (_, ref_seen, ref_here, ref_leads), (_, seen, here, leads) in pairs:
        for key, (count, hit) in (
            ("near", _near_hits(seen, ref_seen)),
            ("near_ref", _near_hits(ref_seen, seen)),
        ):
            n[key] += count
            n[key + "_hit"] += hit
        n["directions"] += 1
        n["here"] += ref_here == here
        n["leads"] += ref_leads == leads
        n["doors_ref"] += ref_leads is not None
        n["doors"] += leads is not None
        n["doors_hit"] += ref_leads is not None and ref_leads == leads
        ref_objects, objects = {category(o.name) for o in ref_seen}, {category(o.name) for o in seen}
        n["objects_ref"] += len(ref_objects)
        n["objects"] += len(objects)
        n["objects_hit"] += len(ref_objects & objects)
    recall = n["objects_hit"] / max(n["objects_ref"], 1)
    precision = n["objects_hit"] / max(n["objects"], 1)
    return {
        "directions": n["directions"],
        "here_room": n["here"] / max(n["directions"], 1),
        "leads_into": n["leads"] / max(n["directions"], 1),
        "doorway_recall": n["doors_hit"] / max(n["doors_ref"], 1),
        "doorway_precision": n["doors_hit"] / max(n["doors"], 1),
        "object_recall": recall,
        "object_precision": precision,
        "object_f1": 2 * recall * precision / max(recall + precision, 1e-9),
        "near_object_recall": n["near_ref_hit"] / max(n["near_ref"], 1),
        "near_object_precision": n["near_hit"] / max(n["near"], 1),
    }


def _auc(positives: Sequence[float], negatives: Sequence[float]) -> float:
    """The chance that a positive scores above a negative (ties count half): the ROC curve's area."""
    if not positives or not negatives:
        return float("nan")
    wins = sum((p > n) + 0.5 * (p == n) for p in positives for n in negatives)
    return wins / (len(positives) * len(negatives))


def near_report(
    rows: Iterable[tuple[list[S.ObjectGroup], list[SeenObject]]], confidence: float = 0.6
) -> dict[str, float]:
    """The segmenter's object groups within NEAR against the reference objects of the same direction."""
    errors: list[float] = []
    real: list[float] = []  # the confidence of near groups with a counterpart
    phantom: list[float] = []  # and of those without
    for groups, ref in rows:
        by_kind: dict[str, list[float]] = {}
        for o in ref:
            by_kind.setdefault(category(o.name), []).append(o.distance)
        for g in groups:
            kind = category(g.name)
            others = by_kind.get(kind, [])
            if others:
                closest = min(others, key=lambda d: abs(d - g.distance))
                if closest <= FAR:
                    errors.append(g.distance - closest)
            if g.distance <= NEAR:
                has = any(d <= NEAR + SLACK for d in others)
                (real if has else phantom).append(g.confidence)
    near = len(real) + len(phantom)
    return {
        "distance_error_median": float(np.median(np.abs(errors))) if errors else float("nan"),
        "distance_bias_median": float(np.median(errors)) if errors else float("nan"),
        "near_groups": near,
        "near_phantom_share": len(phantom) / max(near, 1),
        "near_confidence_auc": _auc(real, phantom),
        f"near_phantoms_below_{confidence}": float(np.mean([c < confidence for c in phantom]))
        if phantom
        else 0.0,
        f"near_real_below_{confidence}": float(np.mean([c < confidence for c in real])) if real else 0.0,
    }


def directions(
    houses: Sequence[int], per_house: int, seg: S.Segmenter, seed: int = 7, multisample: int | None = None
) -> Iterator[tuple[S.PanoramaMaps, float, Described]]:
    """(the segmenter's maps, a view centre's heading, `semantic`'s description of it) for the view
    centres of `per_house` panoramas at nav-graph nodes of each house, rendered with `multisample`
    samples per pixel (None: the sim's default)."""
    from tsnav.services.sim.config import SimConfig
    from tsnav.services.sim.navgraph import build_navgraph
    from tsnav.services.sim.world import World
    from tsnav.world.generator import generate_house

    cfg = SimConfig()
    if multisample is not None:
        cfg = replace(cfg, sensors=replace(cfg.sensors, multisample=multisample))
    for h in houses:
        house = generate_house(h)
        world = World(house, cfg)
        try:
            graph = build_navgraph(house, world.grid, np.random.default_rng([h, 17]))
            rng = np.random.default_rng([seed, h])
            labels = {
                "objects": {str(i): [o.colour, o.category] for i, o in enumerate(house.objects)},
                "rooms": {str(i): r.type for i, r in enumerate(house.rooms)},
            }
            for node in rng.permutation(len(graph.nodes))[:per_house]:
                x, y = graph.nodes[node]
                world.reset(float(x), float(y), float(rng.uniform(0, 2 * math.pi)))
                pano = world.panorama(segmentation=True)
                maps = seg.segment(pano.rgb, pano.depth)
                for heading in view_centres(pano.rgb.shape[0]):
                    yield maps, heading, describe(heading, 2.0, pano.depth, pano.objects, pano.rooms, labels)
        finally:
            world.close()


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--houses", default="1036-1039", type=SF.parse_houses, help="a house seed or a range, e.g. 1036-1039"
    )
    ap.add_argument("--per-house", type=int, default=15, help="panoramas per house")
    ap.add_argument(
        "--weights",
        default=None,
        help="segmenter weights (default: the shipped ones), their group reader beside them",
    )
    ap.add_argument("--near", action="store_true", help="also the near object groups' report")
    ap.add_argument(
        "--no-groups", action="store_true", help="the per-pixel classes alone, without the group reader"
    )
    ap.add_argument(
        "--multisample", type=int, default=None, help="samples per pixel of the render (default: the sim's)"
    )
    args = ap.parse_args(argv)
    seg = S.Segmenter(args.weights, groups=False if args.no_groups else None)
    pairs, groups = [], []
    for maps, heading, ref in directions(args.houses, args.per_house, seg, multisample=args.multisample):
        pairs.append((ref, S.describe_pixels(maps, heading, 2.0, seg.reader)))
        if args.near:
            groups.append(
                (S.object_groups(maps, heading, seg.reader)[:MAX_OBJECTS], ref[1])
            )  # the ones named
    scores = agreement(pairs) | (near_report(groups) if args.near else {})
    for key, value in scores.items():
        print(f"{key:18s} {value:.3f}" if isinstance(value, float) else f"{key:18s} {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
