"""The perception core, no Zenoh in it: a panorama in, up to five described candidates out.

Request and reply maps are in docs/PROTOCOL.md (perception/candidates). The panorama is checked
before anything runs: the number of views, shapes and dtypes, finite depth, the fields present. A
bad one is a `malformed` error naming what is wrong.

The `segmenter` describer reads only the panorama's RGB and depth (never its segmentation or labels):
a small per-pixel model segments the 12 views once per request and each candidate is described from
that, in the `semantic` describer's words (services/perception/segmenter.py).

The `mllm` describer captions all of a step's candidate views in ONE call to the OpenAI-compatible
backend (tsnav.llm, the `[llm]` section), within the request's deadline; the reply's `caption_call`
records it. Captions that fail (endpoint down, timeout, refused, outside the schema) never fail the
request: each candidate keeps the `semantic` description when the panorama has segmentation, else an
empty one, and says why in `caption_error`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from tsnav.kernel import protocol
from tsnav.kernel.descriptions import heading_word
from tsnav.kernel.protocol import MALFORMED, ProtocolError, wrap
from tsnav.llm.calls import call_stage
from tsnav.llm.config import LLMConfig
from tsnav.llm.stages import make_backend, stages_info
from tsnav.services.perception.config import PerceptionConfig
from tsnav.services.perception.describe import describe
from tsnav.services.perception.views import candidate_views
from tsnav.services.perception.waypoints.base import (
    MAX_WAYPOINTS,
    PanoramaMismatch,
    Waypoint,
    WaypointPredictor,
)
from tsnav.services.perception.waypoints.geometric import GeometricPredictor

if TYPE_CHECKING:
    from tsnav.llm.openai_backend import OpenAIBackend

log = logging.getLogger("tsnav.perception")

VIEWS = 12
DESCRIBERS = ("semantic", "segmenter", "tagger", "mllm", "none")
VIEW_FORMS = ("raw", "jpeg", "none")  # how the candidates' views travel back: RGB, JPEG or not at all
# fetch(worker, frame, deadline) -> the panorama map of a sim worker's frame (the service's wiring)
Fetch = Callable[[int, int, float | None], dict[str, Any]]
MIN_WAYS = 2  # fewer from the configured predictor and the geometric one adds its own
OTHER_WAY = np.radians(45)  # a geometric waypoint this far from every learned one is another way
OTHER_WAY_MIN_M = 1.0  # and at least this long: a shorter free way is a gap by furniture, not a way on


def make_predictor(name: str, threads: int = 2) -> WaypointPredictor:
    """The named waypoint predictor (geometric or learned); ValueError for any other name."""
    if name == "geometric":
        return GeometricPredictor()
    if name == "learned":
        from tsnav.services.perception.waypoints.learned import LearnedPredictor

        return LearnedPredictor(threads=threads)
    raise ValueError(f"unknown waypoint predictor {name!r} (geometric, learned)")


def _array(pano: dict, name: str, dtype, ndim: int) -> np.ndarray:
    arr = pano.get(name)
    if not isinstance(arr, np.ndarray):
        raise ProtocolError(MALFORMED, f"panorama field {name!r} is missing or not an array")
    if arr.dtype != np.dtype(dtype) or arr.ndim != ndim:
        raise ProtocolError(
            MALFORMED,
            f"panorama {name!r} must be {np.dtype(dtype)} with {ndim} dims, got {arr.dtype} {arr.shape}",
        )
    if arr.shape[0] != VIEWS:
        raise ProtocolError(
            MALFORMED, f"panorama {name!r} has {arr.shape[0]} views; this service needs {VIEWS}"
        )
    return arr


MIN_HFOV, MAX_HFOV = 10.0, 170.0  # a pinhole view outside these is no camera the describers can read
MIN_SIDE, MAX_SIDE = 8, 2048


def _square_views(name: str, shape: tuple[int, ...]) -> None:
    """Views are square pinhole images (the crops and the back-projection assume it), of a sane size."""
    h, w = shape
    if h != w or not MIN_SIDE <= h <= MAX_SIDE:
        raise ProtocolError(
            MALFORMED,
            f"panorama {name!r} views are {h}x{w}: they must be square, {MIN_SIDE}-{MAX_SIDE} pixels",
        )


def _labels(labels: dict) -> dict[str, dict[int, Any]]:
    """The semantic labels with integer ids and string names: {"objects": {id: [colour, category] or
    name}, "rooms": {id: type}}, checked here so the describer never meets another shape."""
    out: dict[str, dict[int, Any]] = {}
    for part in ("objects", "rooms"):
        table = labels.get(part, {})
        if not isinstance(table, dict):
            raise ProtocolError(MALFORMED, f"panorama labels.{part} must be a map of id to name")
        checked: dict[int, Any] = {}
        for key, name in table.items():
            words = name if isinstance(name, list) and part == "objects" else [name]
            ok_key = isinstance(key, int) or (
                isinstance(key, str) and key.lstrip("-").isdigit() and len(key) < 8
            )
            if not ok_key or not words or not all(isinstance(w, str) and len(w) <= 64 for w in words):
                raise ProtocolError(
                    MALFORMED, f"panorama labels.{part}[{str(key)[:20]!r}] must map an integer id to names"
                )
            checked[int(key)] = name
        out[part] = checked
    return out


def frame_of(msg: dict[str, Any]) -> tuple[int, int]:
    """A request's `frame` reference: (sim worker, frame number), checked."""
    ref = protocol.field(msg, "frame", dict)
    worker, number = protocol.field(ref, "worker", int), protocol.field(ref, "frame", int)
    if worker < 0 or number < 0:
        raise ProtocolError(MALFORMED, "frame worker and number must be non-negative integers")
    return worker, number


def read_panorama(msg: dict[str, Any]) -> dict[str, Any]:
    """The checked panorama of a request: rgb (uint8), depth (float32 m), objects/rooms/labels or None."""
    pano = protocol.field(msg, "panorama", dict)
    if "rgb" in pano:
        rgb = _array(pano, "rgb", np.uint8, 4)
    elif "rgb_jpeg" in pano:
        views = protocol.field(pano, "rgb_jpeg", list)
        if len(views) != VIEWS:
            raise ProtocolError(
                MALFORMED, f"panorama has {len(views)} JPEG views; this service needs {VIEWS}"
            )
        rgb = protocol.unjpeg_views(views)
    else:
        raise ProtocolError(MALFORMED, "panorama has neither 'rgb' nor 'rgb_jpeg'")
    if "depth_mm" in pano:
        depth = protocol.mm_to_depth(_array(pano, "depth_mm", np.uint16, 3))
    else:
        depth = _array(pano, "depth", np.float32, 3)
        if not np.isfinite(depth).all():
            raise ProtocolError(MALFORMED, "panorama depth contains NaN or infinite values")
    if rgb.shape[3] != 3:
        raise ProtocolError(MALFORMED, f"panorama rgb must have 3 channels, got {rgb.shape[3]}")
    _square_views("rgb", rgb.shape[1:3])
    _square_views("depth", depth.shape[1:3])
    hfov = protocol.field(pano, "hfov", float, 90.0)
    if not MIN_HFOV <= hfov <= MAX_HFOV:  # NaN fails both
        raise ProtocolError(MALFORMED, f"panorama hfov {hfov!r} is not {MIN_HFOV:.0f}-{MAX_HFOV:.0f} degrees")
    headings = protocol.field(pano, "headings", list, None)
    if headings is not None and not (
        len(headings) == VIEWS
        and all(isinstance(h, int | float) and not isinstance(h, bool) and math.isfinite(h) for h in headings)
    ):
        raise ProtocolError(MALFORMED, f"panorama headings must be {VIEWS} finite numbers (radians)")
    out = {"rgb": rgb, "depth": depth, "hfov": hfov, "objects": None, "rooms": None, "labels": {}}
    if "objects" in pano or "rooms" in pano:
        out["objects"] = _array(pano, "objects", np.int16, 3)
        out["rooms"] = _array(pano, "rooms", np.int16, 3)
        if out["objects"].shape != out["rooms"].shape:
            raise ProtocolError(MALFORMED, "panorama objects and rooms differ in shape")
        _square_views("objects", out["objects"].shape[1:3])
        out["labels"] = _labels(protocol.field(pano, "labels", dict, {}))
    return out


class Perception:
    """Stateless: every request carries the whole panorama, or names a sim worker's frame, which
    `fetch` (given by the service) brings from that sim."""

    def __init__(
        self, cfg: PerceptionConfig | None = None, llm: LLMConfig | None = None, fetch: Fetch | None = None
    ):
        self.cfg = cfg or PerceptionConfig()
        self.llm = llm or LLMConfig()
        self.fetch = fetch
        self.predictor = make_predictor(self.cfg.predictor, self.cfg.threads)
        # the fallback when the configured predictor finds no way (see candidates)
        self.geometric = (
            self.predictor if isinstance(self.predictor, GeometricPredictor) else GeometricPredictor()
        )
        if self.cfg.describer not in DESCRIBERS:
            raise ValueError(f"unknown describer {self.cfg.describer!r} ({', '.join(DESCRIBERS)})")
        self._tagger = None
        self._segmenter = None
        self._captioner: OpenAIBackend | None = None
        if self.cfg.describer == "mllm":  # a missing model is a configuration error: refuse to start
            self._captioner = cast("OpenAIBackend", make_backend("openai", self.llm))

    @property
    def tagger(self):
        """The tagger model, loaded on first use (only the `tagger` describer needs it)."""
        if self._tagger is None:
            from tsnav.services.perception.tagger import Tagger

            self._tagger = Tagger()
        return self._tagger

    @property
    def segmenter(self):
        """The segmenter model, loaded on first use (only the `segmenter` describer needs it)."""
        if self._segmenter is None:
            from tsnav.services.perception.segmenter import Segmenter

            self._segmenter = Segmenter(
                threads=self.cfg.threads, mirror=self.cfg.segmenter_mirror, groups=self.cfg.segmenter_groups
            )
        return self._segmenter

    @property
    def captioner(self) -> OpenAIBackend:
        """The OpenAI-compatible backend, built on first use (only the `mllm` describer needs it)."""
        if self._captioner is None:
            try:
                self._captioner = cast("OpenAIBackend", make_backend("openai", self.llm))
            except ValueError as exc:
                raise ProtocolError(protocol.BAD_REQUEST, f"the mllm describer cannot run: {exc}") from exc
        return self._captioner

    def concurrency(self) -> int:
        """Requests served at once: as configured, else the LLM's concurrency with mllm, else one."""
        if self.cfg.concurrency > 0:
            return self.cfg.concurrency
        return self.llm.concurrency if self.cfg.describer == "mllm" else 1

    def info(self, msg: dict[str, Any], deadline: float | None = None) -> dict[str, Any]:
        """The describer, how the segmenter reads (run.json records it), and with `mllm` its endpoint
        checked (the navigator asks before any episode)."""
        out: dict[str, Any] = {
            "service": "perception",
            "describer": self.cfg.describer,
            "segmenter": {"mirror": self.cfg.segmenter_mirror, "groups": self.cfg.segmenter_groups},
        }
        if self.cfg.describer == "mllm":
            out["stages"] = stages_info({"describe": self.captioner}, self.llm)
        return {**out, "concurrency": self.concurrency()}

    def caption(
        self, cands: list[dict[str, Any]], views: list[np.ndarray], deadline: float | None
    ) -> dict[str, Any]:
        """Captions every candidate from one call; on failure each keeps its description (the semantic
        one, or empty) with `caption_error`. Returns the call record."""
        backend = self.captioner
        asked = [(v, c["heading_word"], c["distance"]) for v, c in zip(views, cands, strict=True)]
        texts, record = call_stage(
            "describe",
            backend,
            lambda call: backend.describe(asked, call, self.cfg.caption_max_tokens),
            lambda _error: None,
            deadline,
            log,
        )
        for k, c in enumerate(cands):
            if texts is None:
                c.setdefault("description", "")
                c["caption_error"] = record["error"]
            else:
                c["description"] = texts[k]
        return record

    def _waypoints(self, depth: np.ndarray, rgb: np.ndarray) -> tuple[list[Waypoint], str]:
        """The configured predictor's waypoints and the name of what made them. The learned predictor
        can find no way at all, or only the way back, in a cramped spot (wedged between furniture, a
        bedroom corner); the agent then walks to and fro between two points. The depth still shows where
        the floor is free, so the weight-free predictor answers, or adds the ways it finds that are not
        already there and lead at least OTHER_WAY_MIN_M on."""
        try:
            waypoints = self.predictor.predict(depth, rgb)
        except PanoramaMismatch as exc:  # a panorama of another size than the weights': the sender's setup
            raise ProtocolError(
                protocol.BAD_REQUEST,
                f"{exc}: set sim.sensors.depth_size to match, or perception.waypoints = geometric",
            ) from exc
        if len(waypoints) >= MIN_WAYS or self.predictor is self.geometric:
            return waypoints, self.predictor.name
        found = self.geometric.predict(depth, rgb)
        if not waypoints:
            return found, self.geometric.name
        others = [
            w
            for w in found
            if w.distance >= OTHER_WAY_MIN_M
            and all(abs(wrap(w.heading - v.heading)) > OTHER_WAY for v in waypoints)
        ]
        if not others:
            return waypoints, self.predictor.name
        return [*waypoints, *others][:MAX_WAYPOINTS], f"{self.predictor.name}+{self.geometric.name}"

    def _panorama(self, msg: dict[str, Any], deadline: float | None) -> dict[str, Any]:
        """The request's panorama, checked: the one it carries, or the sim frame it names, fetched."""
        if "panorama" in msg or "frame" not in msg:
            return read_panorama(msg)
        worker, number = frame_of(msg)
        if self.fetch is None:
            raise ProtocolError(
                protocol.BAD_REQUEST, "this perception cannot fetch sim frames: send the panorama itself"
            )
        return read_panorama({"panorama": self.fetch(worker, number, deadline)})

    def candidates(self, msg: dict[str, Any], deadline: float | None = None) -> dict[str, Any]:
        """The candidates reply: the checked panorama's waypoints, each with its view and description."""
        describer = protocol.field(msg, "describer", str, self.cfg.describer)
        if describer not in DESCRIBERS:
            raise ProtocolError(
                protocol.BAD_REQUEST, f"unknown describer {describer!r} ({', '.join(DESCRIBERS)})"
            )
        form = protocol.field(msg, "views", str, "jpeg" if self.cfg.view_jpeg else "raw")
        if form not in VIEW_FORMS:
            raise ProtocolError(protocol.BAD_REQUEST, f"unknown views {form!r} ({', '.join(VIEW_FORMS)})")
        fetching = time.perf_counter()
        pano = self._panorama(msg, deadline)
        if describer == "semantic" and pano["objects"] is None:
            raise ProtocolError(MALFORMED, "the semantic describer needs the panorama's objects and rooms")
        began = time.perf_counter()
        waypoints, made_by = self._waypoints(pano["depth"], pano["rgb"])
        predicted = time.perf_counter()
        maps = None
        if describer == "segmenter" and waypoints:  # one pass over the panorama's RGB-D for all candidates
            maps = self.segmenter.segment(pano["rgb"], pano["depth"], pano["hfov"])
        out: list[dict[str, Any]] = []
        # the candidates' own views, made only for what reads them: the reply, the tagger, the captioner
        need_views = form != "none" or describer in ("tagger", "mllm")
        headings = [w.heading for w in waypoints] if need_views else []
        views = candidate_views(pano["rgb"], headings, pano["hfov"], self.cfg.view_size)
        for k, w in enumerate(waypoints):
            cand: dict[str, Any] = {
                "index": k,
                "heading": w.heading,
                "heading_word": heading_word(w.heading),
                "distance": w.distance,
                "score": w.score,
            }
            if form == "jpeg":
                cand["view_jpeg"] = protocol.jpeg_views(views[k][None], 90)[0]
            elif form == "raw":
                cand["view"] = views[k]
            if describer in ("semantic", "mllm") and pano["objects"] is not None:
                text, seen, here, leads = describe(
                    w.heading,
                    w.distance,
                    pano["depth"],
                    pano["objects"],
                    pano["rooms"],
                    pano["labels"],
                    pano["hfov"],
                )
                _describe_as(cand, text, seen, here, leads)
            if maps is not None:
                from tsnav.services.perception.segmenter import describe_pixels

                text, seen, here, leads = describe_pixels(maps, w.heading, w.distance, self.segmenter.reader)
                _describe_as(cand, text, seen, here, leads)
            elif describer == "tagger":
                from tsnav.services.perception.tagger import describe_with_tags

                text, tags, room, leads = describe_with_tags(self.tagger, w.heading, w.distance, views[k])
                cand.update(
                    description=text,
                    room=room,
                    leads_to=leads,
                    tags=[{"category": c, "p": p} for c, p in tags],
                )
            elif describer == "none":
                cand["description"] = ""
            out.append(cand)
        reply: dict[str, Any] = {"candidates": out, "predictor": made_by, "describer": describer}
        if describer == "mllm" and out:
            reply["caption_call"] = self.caption(out, views, deadline)
        done = time.perf_counter()  # where the time went: the waypoints, then their views and texts
        reply["timing_ms"] = {
            "fetch": round(1000 * (began - fetching), 3),
            "predict": round(1000 * (predicted - began), 3),
            "describe": round(1000 * (done - predicted), 3),
        }
        return reply


def _describe_as(cand: dict[str, Any], text: str, seen, here: str | None, leads: str | None) -> None:
    """Put a describer's text, rooms and seen objects on a candidate (semantic and segmenter alike)."""
    cand.update(
        description=text,
        room=here,
        leads_to=leads,
        objects=[{"id": o.id, "name": o.name, "heading": o.heading, "distance": o.distance} for o in seen],
    )
