"""The sim's core: one worker's world serving reset / act / observe / geodesic for one episode at a time.

No Zenoh here: `SimWorker.handle(op, msg)` takes a request's payload and returns the reply's, so the
service (service.py), the in-process system (tsnav.ops.inprocess) and the tests drive the same code.
The payloads are in docs/PROTOCOL.md.
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections import deque
from typing import Any

import numpy as np

from tsnav.kernel import protocol
from tsnav.kernel.errors import UserError
from tsnav.kernel.shm import SharedFrames
from tsnav.services.sim.config import SimConfig
from tsnav.services.sim.scenes import default_pose, reset_key, scene_for_reset
from tsnav.services.sim.world import Action, Pose, World
from tsnav.world.house import House

log = logging.getLogger("tsnav.sim")
ACTIONS = {a.name: a for a in Action}
MAX_POSITIONS = 100_000  # geodesic queries: far more than any episode's trajectory
GEOMETRY = ("frame", "worker", "views", "hfov", "headings")  # a panorama's fields without its pixels
FRAMES_KEPT = 2  # panoramas a worker keeps for `frame` requests: the one perception fetches, and the last


def pose_dict(pose: Pose) -> dict[str, float]:
    """A pose as the protocol's {x, y, heading} map."""
    return {"x": pose.x, "y": pose.y, "heading": pose.heading}


class SimWorker:
    """The core of one worker, with no Zenoh in it: a request map in, a reply map out."""

    def __init__(self, index: int, cfg: SimConfig):
        self.index = index
        self.cfg = cfg
        self.world: World | None = None
        self.scene_key: str | None = None  # what the world was built from: a seed, a name, a house digest
        self.episode_id: str | None = None
        self.on_step = None  # forwarded to each world: publishes poses
        self.last_panorama: dict[str, Any] | None = None  # the newest, until the service publishes it
        self._frames: deque[dict[str, Any]] = deque(maxlen=FRAMES_KEPT)
        # where panoramas are rendered when the service gives a shared-memory ring (tsnav.kernel.shm);
        # else each into a FrameBuffer of its own
        self.ring: SharedFrames | None = None
        # numbers every panorama this worker renders, across episodes, from a random start: a reference
        # to a frame of a sim that has since restarted names none of the new one's
        self._frame_no = int.from_bytes(os.urandom(5), "little")

    def close(self) -> None:
        """Closes the world, if any, so that the next reset builds a new one."""
        if self.world is not None:
            self.world.close()
            self.world = None
            self.scene_key = None

    def handle(self, op: str, msg: dict[str, Any]) -> dict[str, Any]:
        """Serves one request by operation name; only reset is served before an episode has started."""
        if op == "reset":
            return self.reset(msg)
        if self.world is None:
            raise protocol.ProtocolError(
                protocol.NO_EPISODE, f"sim worker {self.index} has no episode: reset first"
            )
        if op == "act":
            return self.act(msg)
        if op == "observe":
            return self.observation(msg)
        if op == "trajectory":
            return self.trajectory()
        if op == "geodesic":
            return self.geodesic(msg)
        if op == "frame":
            return self.frame(msg)
        raise protocol.ProtocolError(
            protocol.BAD_REQUEST,
            f"unknown sim operation {op!r} (reset, act, observe, trajectory, geodesic, frame)",
        )

    def reset(self, msg: dict[str, Any]) -> dict[str, Any]:
        """Starts an episode (rebuilding the world only for a new scene) and returns its first observation."""
        ep = protocol.field(msg, "episode", dict)
        scene = protocol.field(ep, "scene", (int, str))
        house = protocol.field(ep, "house", dict, None)
        start = protocol.field(ep, "start_position", list, None)
        heading = protocol.field(ep, "start_heading", float, 0.0)
        if not math.isfinite(heading):
            raise protocol.ProtocolError(protocol.MALFORMED, "start_heading must be finite radians")
        if start is not None and (
            len(start) != 2 or not all(isinstance(v, int | float) and math.isfinite(v) for v in start)
        ):
            raise protocol.ProtocolError(protocol.MALFORMED, "start_position must be [x, y] in metres")
        try:
            key = reset_key(scene, house)
            if self.world is None or self.scene_key != key:
                built = scene_for_reset(scene, house, self.cfg.scenes_dir)
                self.close()
                self.world = self._build(built, key)
                self.scene_key = key
            self.world.on_step = self.on_step
            if start is None:  # the house's default spot (near the living room's centre), facing +x
                x, y, _ = default_pose(self.world)
                start = [x, y]
            self.world.reset(float(start[0]), float(start[1]), heading)
        except UserError as exc:
            raise protocol.ProtocolError(protocol.BAD_REQUEST, str(exc)) from exc
        self.episode_id = str(ep.get("episode_id", ""))
        return self.observation(msg)

    def _build(self, house: House, key: str) -> World:
        """The world for a house; a house sent by a client that MuJoCo cannot compile is the client's
        error (a seed's house failing is a bug, and stays one)."""
        try:
            return World(house, self.cfg)
        except ValueError as exc:
            if key.startswith("seed:"):
                raise
            raise UserError(f"the house cannot be built: {exc}") from exc

    def act(self, msg: dict[str, Any]) -> dict[str, Any]:
        """Runs an action or a move_to (turns, then steps ahead); the observation with collided and steps."""
        world = self.world
        if "move_to" in msg:
            move = protocol.field(msg, "move_to", dict)
            heading = protocol.field(move, "heading", float)
            distance = protocol.field(move, "distance", float)
            if (
                not (math.isfinite(heading) and math.isfinite(distance))
                or not 0 <= distance <= protocol.MAX_MOVE_M
            ):
                raise protocol.ProtocolError(
                    protocol.BAD_REQUEST,
                    f"move_to needs a finite heading and 0-{protocol.MAX_MOVE_M:.0f} m distance",
                )
            began = time.perf_counter()
            result = world.move_to(heading, distance)
            collided, steps = result.collided, result.steps
        else:
            name = protocol.field(msg, "action", str)
            if name not in ACTIONS:
                raise protocol.ProtocolError(
                    protocol.BAD_REQUEST, f"unknown action {name!r} ({', '.join(ACTIONS)})"
                )
            began = time.perf_counter()
            collided, steps = world.step(ACTIONS[name]), 1
        drive_ms = 1000 * (time.perf_counter() - began)
        out = self.observation(msg)
        out.update(collided=collided, steps=steps)
        out["timing_ms"] = {**out["timing_ms"], "drive": round(drive_ms, 3)}
        return out

    def trajectory(self) -> dict[str, Any]:
        """Every position since reset, one per low-level action: the executed path the evaluator scores."""
        return {
            "episode_id": self.episode_id,
            "positions": np.asarray(self.world.trajectory, dtype=np.float64).reshape(-1, 2),
            "stopped": self.world.stopped,
        }

    def geodesic(self, msg: dict[str, Any]) -> dict[str, Any]:
        """Geodesic metres from positions (default: the trajectory) to a goal. For evaluators and named
        oracle baselines only: the navigator's reasoning never asks (docs/ARCHITECTURE.md)."""
        goal = protocol.field(msg, "goal", list)
        if len(goal) != 2 or not all(isinstance(v, int | float) and math.isfinite(v) for v in goal):
            raise protocol.ProtocolError(protocol.MALFORMED, "goal must be [x, y] in metres")
        positions = msg.get("positions")
        if positions is None:
            positions = np.asarray(self.world.trajectory, dtype=np.float64)
        elif not (
            isinstance(positions, np.ndarray)
            and positions.ndim == 2
            and positions.shape[1] == 2
            and 0 < len(positions) <= MAX_POSITIONS
            and positions.dtype.kind in "fiu"
            and np.isfinite(positions).all()
        ):
            raise protocol.ProtocolError(
                protocol.MALFORMED,
                f"positions must be a finite float (N, 2) array, 1 <= N <= {MAX_POSITIONS}",
            )
        try:
            field = self.world.grid.field(np.asarray(goal, dtype=np.float64))
        except ValueError as exc:
            raise protocol.ProtocolError(protocol.BAD_REQUEST, str(exc)) from exc
        return {"distances": field.distance(np.asarray(positions, dtype=np.float64))}

    def observation(self, msg: dict[str, Any]) -> dict[str, Any]:
        """The pose and step, and unless `panorama` is false the panorama: with its pixels, or with
        `pixels` false only its frame number and geometry (perception then fetches the frame itself)."""
        world = self.world
        out: dict[str, Any] = {
            "episode_id": self.episode_id,
            "worker": self.index,
            "pose": pose_dict(world.pose),
            "step": len(world.trajectory) - 1,
            "stopped": world.stopped,
        }
        out["timing_ms"] = {}  # where the sim's time went: render (and drive, for act)
        if protocol.field(msg, "panorama", bool, True):
            began = time.perf_counter()
            segmentation = protocol.field(msg, "segmentation", bool, self.cfg.sensors.segmentation)
            pixels = protocol.field(msg, "pixels", bool, True)
            body = self._render(segmentation)
            frame = {"episode_id": self.episode_id, "pose": out["pose"], **body}
            self._frames.append(frame)
            self.last_panorama = frame
            out["panorama"] = body if pixels else {k: body[k] for k in GEOMETRY}
            out["timing_ms"]["render"] = round(1000 * (time.perf_counter() - began), 3)
        return out

    def _render(self, segmentation: bool) -> dict[str, Any]:
        """A new panorama's body, numbered: its pixels (packed with sim.compress) and geometry."""
        into = self._frame_buffer(segmentation)
        pano = self.world.panorama(segmentation=segmentation, into=into)
        pack = protocol.Packed if self.cfg.compress else (lambda a: a)
        self._frame_no += 1
        body: dict[str, Any] = {
            "frame": self._frame_no,
            "worker": self.index,
            "views": int(pano.rgb.shape[0]),
            "hfov": self.cfg.sensors.hfov,
            "headings": pano.view_headings.tolist(),
            "depth_mm": pack(protocol.depth_to_mm(pano.depth, out=into.get("depth_mm"))),
        }
        if self.cfg.jpeg:
            body["rgb_jpeg"] = protocol.jpeg_views(pano.rgb, self.cfg.jpeg_quality)
        else:
            body["rgb"] = pack(pano.rgb)
        if pano.objects is not None:
            body["objects"] = pack(pano.objects)
            body["rooms"] = pack(pano.rooms)
            body["labels"] = self.labels(pano.objects, pano.rooms)
        return body

    def _frame_buffer(self, segmentation: bool) -> dict[str, np.ndarray]:
        """The arrays a new panorama's pixels are rendered into: a slot of the service's shared-memory
        ring, so that `frame` and `observe` replies to this host carry only a pointer to them (with
        sim.compress too: arrays are packed only into a frame that carries them, for another host);
        else views of one FrameBuffer, so that every reply and publication carrying them is encoded
        without copying them again, unless the frame is made anew anyway (packed arrays, JPEG views
        larger than its head room): then none. RGB sent as JPEG (sim.jpeg) goes so to every client."""
        s = self.cfg.sensors
        n, seg = s.views, (s.views, s.segmentation_size, s.segmentation_size)
        layout: dict[str, tuple[tuple[int, ...], Any]] = {
            "depth_mm": ((n, s.depth_size, s.depth_size), np.uint16)
        }
        if not self.cfg.jpeg:
            layout["rgb"] = ((n, s.rgb_size, s.rgb_size, 3), np.uint8)
        if segmentation:
            layout["objects"] = (seg, np.int16)
            layout["rooms"] = (seg, np.int16)
        shared = self.ring.arrays(layout) if self.ring is not None else None
        if shared is not None:
            return shared
        return {} if self.cfg.compress or self.cfg.jpeg else protocol.FrameBuffer.arrays(layout)

    def frame(self, msg: dict[str, Any]) -> dict[str, Any]:
        """A panorama this worker rendered lately, by its number, with its pixels: what a perception
        service fetches when the navigator's observation carried only the number."""
        number = protocol.field(msg, "frame", int)
        for kept in self._frames:
            if kept["frame"] == number:
                return {"episode_id": kept["episode_id"], "pose": kept["pose"], "panorama": kept}
        held = ", ".join(str(f["frame"]) for f in self._frames) or "none"
        raise protocol.ProtocolError(
            protocol.NO_FRAME,
            f"sim worker {self.index} no longer holds panorama frame {number} (it keeps its last "
            f"{FRAMES_KEPT}: {held})",
        )

    def labels(self, objects, rooms) -> dict[str, dict]:
        """What the segmentation sensor's ids mean, for the ids in view only (a semantic sensor's
        annotations: category and colour word per object, type per room)."""
        house = self.world.house
        seen_objects = [int(i) for i in set(objects.ravel().tolist()) if i >= 0]
        seen_rooms = [int(i) for i in set(rooms.ravel().tolist()) if i >= 0]
        return {
            "objects": {
                str(i): [house.objects[i].colour, house.objects[i].category] for i in sorted(seen_objects)
            },
            "rooms": {str(i): house.rooms[i].type for i in sorted(seen_rooms)},
        }
