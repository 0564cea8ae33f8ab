"""Compiles a House into one MJCF model: structure, furniture, lights, and the agent with its cameras.

Geom groups: 0 structure (floors, ceiling, merged wall and door-frame meshes), 1 furniture merged into
one mesh per colour (the RGB pass), 2 one mesh per object (the segmentation pass, so pixels map to
objects), 3 collision boxes (walls and object footprints; never drawn), 4 the agent (never drawn, so its
cameras do not see it). Drawn geoms have contype = conaffinity = 0: detail costs nothing in collision,
and the collision set stays upright boxes, which the navigable grid rasterises exactly.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

import mujoco
import numpy as np

from tsnav.services.sim.config import SimConfig
from tsnav.services.sim.meshes import Mesh, axis_rotation, mesh_asset, part_triangles, placed
from tsnav.world.catalogue import CATALOGUE, Part, build_parts
from tsnav.world.house import EXTERIOR, House, PlacedObject, Wall

GROUP_STRUCTURE, GROUP_FURNITURE, GROUP_SEGMENTATION, GROUP_COLLISION, GROUP_AGENT = 0, 1, 2, 3, 4
RGB_GROUPS = (GROUP_STRUCTURE, GROUP_FURNITURE)
SEGMENTATION_GROUPS = (GROUP_STRUCTURE, GROUP_SEGMENTATION)
FRAME_RGB = (0.55, 0.42, 0.30)
CEILING_RGB = (0.96, 0.96, 0.95)
EXTENT = 10.0  # fixed model extent, so the clip planes below are known in metres
ZNEAR, ZFAR = 0.02, 30.0

# name -> (builtin, rgb1, rgb2, mark, markrgb, random, texrepeat)
FLOOR_MATERIALS: dict[str, tuple[str, str, str, str, str, float, str]] = {
    "oak": ("checker", ".62 .45 .28", ".58 .41 .25", "random", ".45 .32 .2", 0.04, "1 7"),
    "walnut": ("checker", ".42 .28 .18", ".38 .25 .16", "random", ".3 .2 .12", 0.04, "1 7"),
    "parquet": ("checker", ".66 .5 .32", ".55 .4 .25", "none", "0 0 0", 0.0, "4 4"),
    "tile_grey": ("checker", ".72 .72 .72", ".68 .68 .7", "edge", ".45 .45 .45", 0.0, "3 3"),
    "tile_beige": ("checker", ".82 .76 .64", ".78 .72 .6", "edge", ".55 .5 .42", 0.0, "3 3"),
    "tile_white": ("checker", ".93 .93 .93", ".9 .9 .92", "edge", ".6 .6 .62", 0.0, "4 4"),
    "tile_blue": ("checker", ".62 .74 .86", ".58 .7 .82", "edge", ".4 .5 .6", 0.0, "4 4"),
    "carpet_beige": ("flat", ".78 .7 .58", ".78 .7 .58", "random", ".7 .62 .5", 0.3, "2 2"),
    "carpet_blue": ("flat", ".36 .44 .6", ".36 .44 .6", "random", ".3 .38 .52", 0.3, "2 2"),
    "carpet_grey": ("flat", ".55 .55 .56", ".55 .55 .56", "random", ".48 .48 .5", 0.3, "2 2"),
}


def _f(*values: float) -> str:
    return " ".join(f"{v:.4g}" for v in values)


def _rgba(rgb: tuple[float, ...], alpha: float = 1.0) -> str:
    return _f(*rgb[:3], alpha if len(rgb) < 4 else rgb[3])


def _materials() -> list[str]:
    lines = []
    for name, (builtin, rgb1, rgb2, mark, markrgb, rand, rep) in FLOOR_MATERIALS.items():
        lines.append(
            f'<texture name="{name}" type="2d" builtin="{builtin}" rgb1="{rgb1}" rgb2="{rgb2}" '
            f'mark="{mark}" markrgb="{markrgb}" random="{rand}" width="64" height="64"/>'
        )
        lines.append(f'<material name="{name}" texture="{name}" texrepeat="{rep}" texuniform="true"/>')
    # lit from below only at grazing angles, so it glows a little to look like a lit ceiling
    lines.append(f'<material name="ceiling" rgba="{_rgba(CEILING_RGB)}" emission="0.6"/>')
    return lines


def _box(
    name: str, centre: tuple[float, float, float], half: tuple[float, float, float], **attrs: str
) -> str:
    extra = " ".join(f"{k}={quoteattr(v)}" for k, v in attrs.items())
    return f'<geom name="{name}" type="box" pos="{_f(*centre)}" size="{_f(*half)}" {extra}/>'


def _wall_pieces(wall: Wall, doors: list[tuple[float, float, float]]) -> list[tuple[float, float, float]]:
    """Splits a wall along its axis around its doors into (start, end, bottom) pieces.

    `doors` holds (centre, width, height) along the wall. Solid pieces start at the floor (bottom 0);
    the lintel over a door starts at the door's height. Ends reach 5 cm past the wall to close corners.
    """
    lo = min(wall.x0, wall.x1) if wall.axis == "x" else min(wall.y0, wall.y1)
    hi = lo + wall.length
    pieces: list[tuple[float, float, float]] = []
    cursor = lo - 0.05
    for centre, width, height in sorted(doors):
        a, b = centre - width / 2, centre + width / 2
        pieces.append((cursor, a, 0.0))
        pieces.append((a, b, height))
        cursor = b
    pieces.append((cursor, hi + 0.05, 0.0))
    return [p for p in pieces if p[1] - p[0] > 1e-6]


def _wall_boxes(house: House) -> list[tuple[int, tuple[float, float, float], tuple[float, float, float]]]:
    """Every wall slab as (room it faces, centre, half extents): one slab per side of an interior wall,
    so each room shows its own paint, and lintels over doorways."""
    out = []
    h = house.wall_height
    for wall in house.walls:
        on_wall = [
            (d.x if wall.axis == "x" else d.y, d.width, d.height)
            for d in house.doors
            if d.axis == wall.axis
            and tuple(sorted(d.rooms)) == tuple(sorted(wall.rooms))
            and abs((d.y - wall.y0) if wall.axis == "x" else (d.x - wall.x0)) < 1e-6
        ]
        sides = [(s, rid) for s, rid in ((-1, wall.rooms[0]), (1, wall.rooms[1])) if rid != EXTERIOR]
        t = wall.thickness
        slab = t / 2 if len(sides) == 2 else t
        for a, b, bottom in _wall_pieces(wall, on_wall):
            for s, rid in sides:
                offset = s * slab / 2 if len(sides) == 2 else 0.0
                along, zc, hz = (a + b) / 2, (bottom + h) / 2, (h - bottom) / 2
                if wall.axis == "x":
                    out.append((rid, (along, wall.y0 + offset, zc), ((b - a) / 2, slab / 2, hz)))
                else:
                    out.append((rid, (wall.x0 + offset, along, zc), (slab / 2, (b - a) / 2, hz)))
    return out


def _door_frames(house: House) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """Wooden jambs and a head around each doorway, a little proud of the wall on both sides."""
    trim, depth = 0.05, 0.14
    out = []
    for door in house.doors:
        if door.kind != "door":
            continue
        w, hgt = door.width, door.height
        for along, zc, half_along, hz in (
            (-(w / 2 + trim / 2), hgt / 2, trim / 2, hgt / 2),
            (w / 2 + trim / 2, hgt / 2, trim / 2, hgt / 2),
            (0.0, hgt + trim / 2, w / 2 + trim, trim / 2),
        ):
            if door.axis == "x":
                out.append(((door.x + along, door.y, zc), (half_along, depth / 2, hz)))
            else:
                out.append(((door.x, door.y + along, zc), (depth / 2, half_along, hz)))
    return out


class _Batches:
    """Drawn parts of one kind, merged into one mesh per colour (one draw call each), or, with
    merge=False, kept as one primitive geom per part (for the benchmark that shows what merging buys)."""

    def __init__(self, prefix: str, merge: bool = True):
        self.prefix = prefix
        self.merge = merge
        self.meshes: dict[tuple[float, ...], Mesh] = {}
        self.primitives: list[str] = []

    def add_part(self, part: Part, x: float = 0.0, y: float = 0.0, z: float = 0.0, yaw: float = 0.0) -> None:
        """Adds a part at (x, y, z) turned by yaw: to its colour's mesh, or as its own geom unmerged."""
        if self.merge:
            v, n, f = part_triangles(part)
            v, n = placed(v, n, x, y, z, yaw)
            key = tuple(round(float(c), 3) for c in part.rgba)
            self.meshes.setdefault(key, Mesh()).add(v, n, f)
            return
        c, s = math.cos(yaw), math.sin(yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ axis_rotation(part.axis)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, rot.ravel())
        pos = np.array([x, y, z]) + np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.asarray(
            part.pos
        )
        self.primitives.append(
            f'<geom name="{self.prefix}_p{len(self.primitives)}" type="{part.shape}" size="{_f(*part.size)}" '
            f'pos="{_f(*pos)}" quat="{_f(*quat)}" rgba="{_f(*part.rgba)}" group="{{group}}" contype="0" conaffinity="0"/>'
        )

    def add_box(self, rgba, centre, half) -> None:
        """Adds a box part from its RGBA, centre and half sizes."""
        self.add_part(Part("box", tuple(half), tuple(centre), tuple(rgba)))

    def emit(self, group: int) -> tuple[list[str], list[str]]:
        """The mesh assets and the geoms that draw them in `group` (no assets when unmerged)."""
        if not self.merge:
            return [], [g.replace("{group}", str(group)) for g in self.primitives]
        assets, geoms = [], []
        for k, (rgba, mesh) in enumerate(self.meshes.items()):
            name = self.prefix if len(self.meshes) == 1 else f"{self.prefix}_{k}"
            assets.append(mesh_asset(name, mesh))
            geoms.append(
                f'<geom name="{name}" type="mesh" mesh="{name}" rgba="{_f(*rgba)}" group="{group}" '
                f'contype="0" conaffinity="0"/>'
            )
        return assets, geoms


def object_parts(house: House, obj: PlacedObject) -> list[Part]:
    """The visual parts of one placed object, reproducible from the house seed and the object id."""
    rng = np.random.default_rng([house.seed, obj.id])
    return build_parts(CATALOGUE[obj.category], obj.width, obj.depth, obj.height, obj.colour, rng)


def _body(house: House, merge: bool = True, drawn: bool = True) -> tuple[list[str], list[str]]:
    """Assets and worldbody geoms of the static house: drawn meshes plus invisible collision boxes
    (drawn=False: the collision boxes alone, all that the navigable grid reads)."""
    rooms = {r.id: r for r in house.rooms}
    geoms: list[str] = []
    assets: list[str] = []
    for room in house.rooms if drawn else ():
        r = room.rect
        geoms.append(
            _box(
                f"floor_{room.id}",
                (*r.centre, -0.01),
                (r.width / 2, r.depth / 2, 0.01),
                material=room.floor,
                group=str(GROUP_STRUCTURE),
                contype="0",
                conaffinity="0",
            )
        )
        geoms.append(
            _box(
                f"ceiling_{room.id}",
                (*r.centre, house.wall_height + 0.02),
                (r.width / 2, r.depth / 2, 0.02),
                material="ceiling",
                group=str(GROUP_STRUCTURE),
                contype="0",
                conaffinity="0",
            )
        )
    # one wall mesh per room, so a segmentation pixel on a wall names its room
    walls = {r.id: _Batches(f"walls_room_{r.id}", merge) for r in house.rooms}
    for k, (rid, centre, half) in enumerate(_wall_boxes(house)):
        if drawn:
            walls[rid].add_box((*rooms[rid].wall_rgb, 1.0), centre, half)
        geoms.append(_box(f"wall_{k}", centre, half, group=str(GROUP_COLLISION), rgba="0.5 0.5 0.5 1"))
    frames = _Batches("doorframes", merge)
    for centre, half in _door_frames(house) if drawn else ():
        frames.add_box((*FRAME_RGB, 1.0), centre, half)
    furniture = _Batches("furniture", merge)
    for obj in house.objects:
        if drawn:
            per_object = Mesh()
            for part in object_parts(house, obj):
                furniture.add_part(part, obj.x, obj.y, obj.z, obj.yaw)
                v, n, f = part_triangles(part)
                per_object.add(*placed(v, n, obj.x, obj.y, obj.z, obj.yaw), f)
            name = f"obj_{obj.id}_{obj.category}"
            assets.append(mesh_asset(name, per_object))
            geoms.append(
                f'<geom name="{name}" type="mesh" mesh="{name}" rgba="1 1 1 1" group="{GROUP_SEGMENTATION}" '
                f'contype="0" conaffinity="0"/>'
            )
        if obj.blocks:
            c, s = math.cos(obj.yaw), math.sin(obj.yaw)
            quarter = round(obj.yaw / (math.pi / 2)) % 2
            hx, hy = (obj.depth / 2, obj.width / 2) if quarter else (obj.width / 2, obj.depth / 2)
            if abs(c * s) > 1e-6:
                raise ValueError(f"object {obj.id} has yaw {obj.yaw}: only quarter turns are supported")
            geoms.append(
                _box(
                    f"obj_{obj.id}_collision",
                    (obj.x, obj.y, obj.z + obj.height / 2),
                    (hx, hy, obj.height / 2),
                    group=str(GROUP_COLLISION),
                    rgba="1 0 0 0.3",
                )
            )
    batched = [(b, GROUP_STRUCTURE) for b in walls.values()] + [
        (frames, GROUP_STRUCTURE),
        (furniture, GROUP_FURNITURE),
    ]
    for batches, group in batched if drawn else ():
        a, g = batches.emit(group)
        assets += a
        geoms += g
    return assets, geoms


def _lights(house: House, shadows: bool) -> list[str]:
    """One ceiling light per room; OpenGL's fixed pipeline uses at most 8, so the largest rooms win."""
    rooms = sorted(house.rooms, key=lambda r: -r.rect.area)[:7]
    lines = []
    for room in rooms:
        cx, cy = room.rect.centre
        lines.append(
            f'<light name="light_{room.id}" pos="{_f(cx, cy, house.wall_height - 0.25)}" dir="0 0 -1" '
            f'directional="false" castshadow="{str(shadows).lower()}" diffuse="0.32 0.3 0.27" specular="0.05 0.05 0.05" '
            f'cutoff="180" exponent="0" attenuation="1 0.1 0.05"/>'
        )
    return lines


def _agent(cfg: SimConfig) -> list[str]:
    a, s = cfg.agent, cfg.sensors
    lines = [
        '<body name="agent" pos="0 0 0">',
        '<joint name="agent_x" type="slide" axis="1 0 0" limited="false"/>',
        '<joint name="agent_y" type="slide" axis="0 1 0" limited="false"/>',
        '<joint name="agent_yaw" type="hinge" axis="0 0 1" limited="false"/>',
        f'<geom name="agent" type="cylinder" size="{_f(a.radius, a.height / 2)}" pos="0 0 {a.height / 2:.4g}" '
        f'group="{GROUP_AGENT}" rgba="0.2 0.4 0.9 1" mass="30"/>',
    ]
    # view i looks i * (360 / views) degrees clockwise of straight ahead; a camera looks along its -z
    for i in range(s.views):
        phi = -2 * math.pi * i / s.views
        right = (math.sin(phi), -math.cos(phi), 0.0)
        lines.append(
            f'<camera name="view_{i}" pos="0 0 {a.camera_height:.4g}" xyaxes="{_f(*right)} 0 0 1" fovy="{s.hfov:.6g}"/>'
        )
    lines.append("</body>")
    return lines


def house_to_mjcf(house: House, cfg: SimConfig | None = None, merge: bool = True, drawn: bool = True) -> str:
    """The whole house and agent as an MJCF document (merge=False: one geom per drawn part; drawn=False:
    nothing drawn, only what collides, for a navigable grid in a fraction of the time)."""
    cfg = cfg or SimConfig()
    s = cfg.sensors
    size = max(s.rgb_size, s.depth_size, s.segmentation_size)
    assets, geoms = _body(house, merge, drawn)
    lines = [
        f'<mujoco model="tsnav_house_{house.seed}">',
        '<compiler angle="radian"/>',
        '<option gravity="0 0 0"/>',
        f'<statistic extent="{EXTENT}" center="{_f(*house.outline.centre, 1.0)}"/>',
        "<visual>",
        f'<global offwidth="{size}" offheight="{size}"/>',
        f'<map znear="{ZNEAR / EXTENT}" zfar="{ZFAR / EXTENT}"/>',
        '<headlight ambient="0.33 0.33 0.33" diffuse="0.22 0.22 0.22" specular="0 0 0"/>',
        f'<quality offsamples="{s.multisample}" shadowsize="{2048 if s.shadows else 0}"/>',
        "</visual>",
        "<asset>",
        *_materials(),
        *assets,
        "</asset>",
        "<worldbody>",
        *_lights(house, s.shadows),
        *geoms,
        *_agent(cfg),
        "</worldbody>",
        "</mujoco>",
    ]
    return "\n".join(lines)
