"""The simulated world: one house compiled into MuJoCo, the agent's pose, actions and sensors.

Conventions (docs/ARCHITECTURE.md): positions are metres in the house frame; `heading` is the agent's
yaw in radians, counter-clockwise from +x. Panorama view i looks i * 30 degrees clockwise of the
heading, and relative headings handed to `move_to` are clockwise-positive, as in CWP and R2R.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import mujoco
import numpy as np

from tsnav.kernel.errors import UserError
from tsnav.services.sim.config import SimConfig
from tsnav.services.sim.mjcf import house_to_mjcf
from tsnav.services.sim.navmesh import GridSpec, NavGrid
from tsnav.services.sim.render import PanoramaRenderer
from tsnav.world.house import EXTERIOR, House

PENETRATION_TOLERANCE = 1e-4  # metres; contacts shallower than this count as touching, not colliding
SUBSTEP = 0.05  # a forward step is checked in pieces this long, so it slides instead of tunnelling


class Action(enum.IntEnum):
    """Habitat's low-level action ids."""

    STOP = 0
    MOVE_FORWARD = 1
    TURN_LEFT = 2
    TURN_RIGHT = 3


class PoseError(UserError, ValueError):
    """A requested pose the agent cannot occupy."""


@dataclass(frozen=True)
class Pose:
    x: float
    y: float
    heading: float

    @property
    def xy(self) -> np.ndarray:
        """The position as an (x, y) array."""
        return np.array([self.x, self.y])


@dataclass
class Panorama:
    rgb: np.ndarray  # (views, H, W, 3) uint8
    depth: np.ndarray  # (views, H, W) float32 metres
    objects: np.ndarray | None  # (views, S, S) int16 object id, -1 for structure or nothing
    rooms: np.ndarray | None  # (views, S, S) int16 room id of the seen surface, -1 for nothing
    pose: Pose
    view_headings: np.ndarray = field(default_factory=lambda: np.zeros(0))  # world yaw of each view


@dataclass
class MoveResult:
    collided: bool
    steps: int  # low-level actions carried out


def room_raster(house: House, spec: GridSpec) -> np.ndarray:
    """Room id of every grid cell, EXTERIOR outside the house (rooms partition the outline)."""
    out = np.full(spec.shape, EXTERIOR, dtype=np.int16)
    r = spec.resolution
    for room in house.rooms:
        rc = room.rect
        i0 = max(math.ceil((rc.y0 - spec.y0) / r - 1e-9), 0)
        i1 = min(math.floor((rc.y1 - spec.y0) / r + 1e-9) + 1, spec.shape[0])
        j0 = max(math.ceil((rc.x0 - spec.x0) / r - 1e-9), 0)
        j1 = min(math.floor((rc.x1 - spec.x0) / r + 1e-9) + 1, spec.shape[1])
        out[i0:i1, j0:j1] = room.id
    return out


class World:
    """A house, its MuJoCo model and the agent in it. Not thread-safe; one episode at a time."""

    def __init__(
        self, house: House, cfg: SimConfig | None = None, merge_meshes: bool = True, drawn: bool = True
    ):
        """drawn=False: a world that collides and has a navigable grid but renders nothing (datasets)."""
        self.house = house
        self.cfg = cfg or SimConfig()
        self.model = mujoco.MjModel.from_xml_string(house_to_mjcf(house, self.cfg, merge_meshes, drawn))
        self.data = mujoco.MjData(self.model)
        self._agent_geom = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "agent")
        self._qx = self.model.jnt_qposadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, "agent_x")]
        self._qy = self.model.jnt_qposadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, "agent_y")]
        self._qyaw = self.model.jnt_qposadr[
            mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, "agent_yaw")
        ]
        self._geom_object, self._geom_room = self._geom_tables()
        self._renderer: PanoramaRenderer | None = None
        self._grid: NavGrid | None = None
        self.pose = Pose(0.0, 0.0, 0.0)
        self.trajectory: list[tuple[float, float]] = []
        self.on_step: Callable[[Pose], None] | None = None  # called after every low-level action
        self.stopped = False
        self._set_qpos(0.0, 0.0, 0.0)
        mujoco.mj_kinematics(self.model, self.data)

    # ----------------------------------------------------------------- model queries
    def _geom_tables(self) -> tuple[np.ndarray, np.ndarray]:
        """Object id and room id per model geom id + 1 (-1 where none; entry 0 is "no geom"), from names."""
        objects = np.full(self.model.ngeom + 1, -1, dtype=np.int16)
        rooms = np.full(self.model.ngeom + 1, -1, dtype=np.int16)
        for g in range(self.model.ngeom):
            name = mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
            if name.startswith("obj_"):
                objects[g + 1] = int(name.split("_")[1])
                rooms[g + 1] = self.house.objects[objects[g + 1]].room
            elif name.startswith(("floor_", "ceiling_")):
                rooms[g + 1] = int(name.split("_")[1])
            elif name.startswith("walls_room_"):
                rooms[g + 1] = int(name.split("_")[2])
        return objects, rooms

    def _set_qpos(self, x: float, y: float, heading: float) -> None:
        self.data.qpos[self._qx] = x
        self.data.qpos[self._qy] = y
        self.data.qpos[self._qyaw] = heading

    def _contacts(self, x: float, y: float) -> list[tuple[int, float, np.ndarray]]:
        """MuJoCo contacts of the agent standing at (x, y): (other geom, depth, push-out normal xy)."""
        self._set_qpos(x, y, self.pose.heading)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_collision(self.model, self.data)
        out = []
        for k in range(self.data.ncon):
            c = self.data.contact[k]
            if c.dist >= -PENETRATION_TOLERANCE:
                continue
            if c.geom1 == self._agent_geom:
                other, normal = c.geom2, -np.array(c.frame[:2])
            elif c.geom2 == self._agent_geom:
                other, normal = c.geom1, np.array(c.frame[:2])
            else:
                continue
            out.append((int(other), float(c.dist), normal))
        return out

    def collides(self, x: float, y: float) -> bool:
        """Whether the agent's cylinder at (x, y) penetrates anything, by MuJoCo's collision detection."""
        hit = bool(self._contacts(x, y))
        self._set_qpos(self.pose.x, self.pose.y, self.pose.heading)
        return hit

    def describe_geom(self, g: int) -> str:
        """A geom in words for messages: 'the <object name>', 'a wall', or its MJCF name."""
        obj = self._geom_object[g + 1]
        if obj >= 0:
            return f"the {self.house.objects[obj].name}"
        name = mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom {g}"
        return "a wall" if name.startswith("wall") else name

    @property
    def grid(self) -> NavGrid:
        """The navigable floor, built on first use (about a second for a large house)."""
        if self._grid is None:
            o = self.house.outline
            spec_bounds = (o.x0, o.y0, o.x1, o.y1)
            mujoco.mj_kinematics(self.model, self.data)
            self._grid = NavGrid.from_model(
                self.model,
                self.data,
                self._agent_geom,
                self.cfg.agent.radius,
                self.cfg.agent.height,
                spec_bounds,
                self.cfg.grid_resolution,
                inside=lambda spec: room_raster(self.house, spec) != EXTERIOR,
            )
        return self._grid

    # ----------------------------------------------------------------- acting
    def reset(self, x: float, y: float, heading: float) -> Pose:
        """Places the agent and starts a new trajectory; refuses a pose inside a wall or object."""
        o = self.house.outline
        if not (o.x0 < x < o.x1 and o.y0 < y < o.y1):
            raise PoseError(
                f"pose ({x:.2f}, {y:.2f}) is outside the house (x {o.x0}..{o.x1}, y {o.y0}..{o.y1})"
            )
        hits = self._contacts(x, y)
        if hits:
            what = self.describe_geom(min(hits, key=lambda h: h[1])[0])
            raise PoseError(f"pose ({x:.2f}, {y:.2f}) collides with {what}")
        self.pose = Pose(float(x), float(y), float(heading))
        self._set_qpos(x, y, heading)
        self.trajectory = [(float(x), float(y))]
        self.stopped = False
        return self.pose

    def _advance(self, distance: float) -> bool:
        """Moves forward along the heading, sliding along obstacles; True if anything blocked it."""
        direction = np.array([math.cos(self.pose.heading), math.sin(self.pose.heading)])
        pos = self.pose.xy
        remaining, blocked = distance, False
        while remaining > 1e-9:
            step = min(SUBSTEP, remaining)
            remaining -= step
            delta = direction * step
            hits = self._contacts(*(pos + delta))
            if not hits:
                pos = pos + delta
                continue
            blocked = True
            moved = False
            for _, _, normal in sorted(hits, key=lambda h: h[1]):
                n = normal / (np.linalg.norm(normal) + 1e-12)
                slide = delta - min(float(delta @ n), 0.0) * n
                if np.linalg.norm(slide) > 1e-6 and not self._contacts(*(pos + slide)):
                    pos, moved = pos + slide, True
                    break
            if not moved:
                break
        self.pose = Pose(float(pos[0]), float(pos[1]), self.pose.heading)
        self._set_qpos(self.pose.x, self.pose.y, self.pose.heading)
        return blocked

    def step(self, action: Action | int) -> bool:
        """One low-level action; returns whether it collided. Every resulting position is recorded."""
        action = Action(action)
        a = self.cfg.agent
        collided = False
        if action == Action.STOP:
            self.stopped = True
        elif action == Action.MOVE_FORWARD:
            collided = self._advance(a.forward_step)
        else:
            sign = 1.0 if action == Action.TURN_LEFT else -1.0
            heading = (self.pose.heading + sign * math.radians(a.turn_angle)) % (2 * math.pi)
            self.pose = Pose(self.pose.x, self.pose.y, heading)
            self._set_qpos(self.pose.x, self.pose.y, heading)
        self.trajectory.append((self.pose.x, self.pose.y))
        if self.on_step is not None:
            self.on_step(self.pose)
        return collided

    def move_to(self, relative_heading: float, distance: float) -> MoveResult:
        """Turns towards a relative heading (radians, clockwise-positive) and walks `distance` metres.

        Carried out as 15-degree turns then 0.25 m forward steps, each a collision-checked low-level
        action, as VLN-CE agents do; the heading is quantised to the turn angle.
        """
        a = self.cfg.agent
        turn = math.radians(a.turn_angle)
        rel = (relative_heading + math.pi) % (2 * math.pi) - math.pi
        turns = round(abs(rel) / turn)
        action = Action.TURN_RIGHT if rel > 0 else Action.TURN_LEFT
        steps = 0
        for _ in range(turns):
            self.step(action)
            steps += 1
        collided = False
        for _ in range(round(max(distance, 0.0) / a.forward_step)):
            collided |= self.step(Action.MOVE_FORWARD)
            steps += 1
        return MoveResult(collided=collided, steps=steps)

    # ----------------------------------------------------------------- sensing
    def view_headings(self) -> np.ndarray:
        """World yaw of each panorama view: view 0 along the agent's heading, the rest clockwise."""
        n = self.cfg.sensors.views
        return (self.pose.heading - 2 * math.pi * np.arange(n) / n) % (2 * math.pi)

    def panorama(
        self, segmentation: bool | None = None, into: Mapping[str, np.ndarray] | None = None
    ) -> Panorama:
        """The 12-view RGB-D panorama (and segmentation) from the current pose. `into` may hold arrays
        for `rgb`, `objects` and `rooms` to fill instead of new ones (a frame's own memory)."""
        into = into or {}
        if self._renderer is None:
            self._renderer = PanoramaRenderer(self.model, self.cfg.sensors)
        self._set_qpos(self.pose.x, self.pose.y, self.pose.heading)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        raw = self._renderer.render(self.data, segmentation, into.get("rgb"))
        objects = rooms = None
        if raw.geom_ids is not None:
            shifted = raw.geom_ids + 1  # 0 for "nothing", which the tables map to -1
            objects = np.take(self._geom_object, shifted, out=into.get("objects"))
            rooms = np.take(self._geom_room, shifted, out=into.get("rooms"))
        return Panorama(raw.rgb, raw.depth, objects, rooms, self.pose, self.view_headings())

    def close(self) -> None:
        """Releases the renderer and its GL context; a later panorama opens a new one."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
