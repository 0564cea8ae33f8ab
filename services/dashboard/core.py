"""The dashboard's board: what the bus said, kept for the pages (episodes, pictures, health, progress).

Zenoh threads write to it (`on_*`: decode, fold in, never block on a page); the web server's tasks read
`changes(since)`, which hands each page only what changed since its last push. Panoramas are the bulk
of the bus (about 4 MB each): a callback only keeps the newest raw payload per key, and `take_panoramas`
gives them to the one thread that draws pictures at `frame_hz`, so a busy bus drops frames, not pages.
"""

from __future__ import annotations

import threading
import time
from collections import Counter, OrderedDict
from typing import Any

from tsnav.kernel import protocol
from tsnav.services.dashboard.episode import EpisodeView
from tsnav.services.dashboard.pictures import MapPicture, house_of, map_picture
from tsnav.world.topdown import strip_jpeg


class Board:
    """The dashboard's state, shared between Zenoh callbacks, the picture thread and the web server."""

    def __init__(self, namespace: str, max_episodes: int = 200):
        self.namespace = namespace
        self.max_episodes = max_episodes
        self._lock = threading.Lock()
        self.version = 0  # raised by every change; a page asks for what changed since its last
        self._episodes: OrderedDict[str, EpisodeView] = OrderedDict()
        self._changed: dict[str, int] = {}  # episode -> version of its last change
        self._frames: dict[str, tuple[int, bytes]] = {}  # episode -> (picture number, JPEG strip)
        self._pending: dict[str, bytes] = {}  # key -> newest panorama payload not yet drawn
        self._maps: dict[str, MapPicture | None] = {}  # scene -> its map (None: no house known here)
        self.live: dict[str, protocol.LiveInfo] = {}
        self.progress: dict[str, Any] | None = None
        self.dropped = 0  # panoramas never drawn because a newer one came first
        self.drawn = 0
        self.bad: Counter = Counter()  # key kind -> messages that were not tsnav messages
        self.started = time.time()

    # -- from the bus (Zenoh threads)
    def on_event(self, key: str, payload: bytes) -> None:
        """An episode event: folded into its episode's view."""
        event = self._decode(payload, "episode events")
        if event is None or not isinstance(event.get("episode_id"), str):
            return
        with self._lock:
            view = self._view(event["episode_id"])
            view.apply(event)
            self._touch(view.episode_id)

    def on_pose(self, key: str, payload: bytes) -> None:
        """The sim's pose after a low-level action: moves the agent on the map between waypoints."""
        msg = self._decode(payload, "sim pose")
        if msg is None or not isinstance(msg.get("episode_id"), str):
            return
        with self._lock:
            view = self._episodes.get(msg["episode_id"])
            if view is not None and view.result is None and isinstance(msg.get("pose"), dict):
                try:
                    view.pose = {k: float(msg["pose"][k]) for k in ("x", "y", "heading")}
                except (KeyError, TypeError, ValueError):
                    self.bad["sim pose"] += 1
                    return
                self._touch(view.episode_id)

    def on_panorama(self, key: str, payload: bytes) -> None:
        """A sim panorama: kept raw, newest only, for the picture thread."""
        with self._lock:
            if key in self._pending:
                self.dropped += 1
            self._pending[key] = payload

    def on_progress(self, payload: bytes) -> None:
        """An evaluation's progress: the running figures, and the episode just scored with its outcome."""
        msg = self._decode(payload, "eval progress")
        if msg is None:
            return
        episode = msg.get("episode") if isinstance(msg.get("episode"), dict) else {}
        with self._lock:
            self.progress = {k: v for k, v in msg.items() if k not in ("episode", "v")}
            eid = episode.get("episode_id")
            if isinstance(eid, str):
                self._view(eid).outcome = episode
                self._touch(eid)
            self.version += 1

    def on_live(self, key: str, deleted: bool) -> None:
        """A liveliness token appeared or went away."""
        try:
            info = protocol.LiveInfo.parse(key)
        except ValueError:
            self.bad["liveliness"] += 1
            return
        with self._lock:
            if deleted:
                self.live.pop(key, None)
            else:
                self.live[key] = info
            self.version += 1

    def others_live(self) -> bool:
        """Whether a service other than a dashboard is live in the namespace."""
        with self._lock:
            return any(i.service != "dashboard" for i in self.live.values())

    # -- the picture thread
    def take_panoramas(self) -> list[bytes]:
        """The newest panorama of each key not drawn yet (and forgets them)."""
        with self._lock:
            out, self._pending = list(self._pending.values()), {}
        return out

    def draw(self, payload: bytes) -> None:
        """Turns a panorama publication into its episode's strip picture (PROTOCOL.md, sim/panorama)."""
        msg = self._decode(payload, "sim panorama")
        if msg is None or not isinstance(msg.get("episode_id"), str):
            return
        try:
            jpeg = strip_jpeg(msg)
        except (KeyError, TypeError, ValueError):
            with self._lock:
                self.bad["sim panorama"] += 1
            return
        eid = msg["episode_id"]
        with self._lock:
            number = self._frames.pop(eid, (0, b""))[0] + 1
            self._frames[eid] = (number, jpeg)  # newest last: the oldest go first beyond the limit
            while len(self._frames) > self.max_episodes:
                del self._frames[next(iter(self._frames))]
            self.drawn += 1
            if eid in self._episodes:
                self._touch(eid)

    def draw_maps(self) -> None:
        """Draws the map of each house an episode names and that has none yet."""
        with self._lock:
            scenes = {str(v.scene) for v in self._episodes.values() if v.scene is not None}
            todo = scenes - set(self._maps)
        for scene in todo:
            house = house_of(scene, files=False)  # a bus message may not make it read a file
            picture = map_picture(house) if house is not None else None
            with self._lock:
                self._maps[scene] = picture
                self.version += 1

    # -- for the pages
    def frame(self, episode_id: str) -> bytes | None:
        """The episode's newest panorama strip (JPEG)."""
        with self._lock:
            got = self._frames.get(episode_id)
        return got[1] if got else None

    def map_png(self, scene: str) -> bytes | None:
        """The map of a house an episode named (PNG), once drawn."""
        with self._lock:
            picture = self._maps.get(scene)
        return picture.png if picture else None

    def changes(self, since: int) -> tuple[int, dict[str, Any]]:
        """(version now, what a page that has seen `since` needs): the episodes changed since, the list
        of all episodes, maps, service health, evaluation progress."""
        with self._lock:
            changed = {
                eid: {**self._episodes[eid].snapshot(), "picture": self._frames.get(eid, (0, b""))[0]}
                for eid, v in self._changed.items()
                if v > since and eid in self._episodes
            }
            listing = [
                {"episode_id": e.episode_id, "status": e.status(), "worker": e.worker, "updated": e.updated}
                for e in self._episodes.values()
            ]
            maps = {s: m.frame for s, m in self._maps.items() if m is not None}
            health = [
                {"service": i.service, "instance": i.instance, "host": i.host, "since": i.since}
                for i in sorted(self.live.values(), key=lambda i: (i.service, i.instance))
            ]
            state = {
                "namespace": self.namespace,
                "episodes": changed,
                "listing": listing,
                "maps": maps,
                "health": health,
                "progress": self.progress,
                "frames": {"drawn": self.drawn, "dropped": self.dropped},
                "bad": dict(self.bad),
            }
            return self.version, state

    # -- inside
    def _view(self, episode_id: str) -> EpisodeView:
        view = self._episodes.get(episode_id)
        if view is None:
            view = self._episodes[episode_id] = EpisodeView(episode_id)
            self._forget_old()
        return view

    def _forget_old(self) -> None:
        """Keeps at most max_episodes: the oldest ended ones go (a running one is never dropped)."""
        while len(self._episodes) > self.max_episodes:
            ended = next((e for e, v in self._episodes.items() if not v.running()), None)
            if ended is None:
                return
            del self._episodes[ended]
            self._changed.pop(ended, None)
            self._frames.pop(ended, None)

    def _touch(self, episode_id: str) -> None:
        self.version += 1
        self._changed[episode_id] = self.version

    def _decode(self, payload: bytes, what: str) -> dict[str, Any] | None:
        try:
            msg = protocol.decode(payload)
        except Exception:  # someone else's bytes on our keys: counted, shown, never fatal
            msg = None
        if not isinstance(msg, dict):
            with self._lock:
                self.bad[what] += 1
            return None
        return msg
