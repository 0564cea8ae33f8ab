"""Triangle meshes of primitive parts, merged so the renderer issues few draw calls.

On a CPU OpenGL (Mesa llvmpipe) a panorama's cost is dominated by per-geom work: 12 views times every
drawn geom. Static furniture never moves, so its primitives are baked into a handful of meshes (one per
colour for the RGB pass, one per object for the segmentation pass). Boxes get one vertex per face
corner, so their normals stay flat; round shapes get smooth normals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tsnav.world.catalogue import Part

SEGMENTS = 16  # around a cylinder; enough for a round look at 224 px


@dataclass
class Mesh:
    vertices: list[np.ndarray] = field(default_factory=list)
    normals: list[np.ndarray] = field(default_factory=list)
    faces: list[np.ndarray] = field(default_factory=list)
    count: int = 0

    def add(self, v: np.ndarray, n: np.ndarray, f: np.ndarray) -> None:
        """Appends one piece's vertices, normals and faces, its face indices shifted past those held."""
        self.vertices.append(v)
        self.normals.append(n)
        self.faces.append(f + self.count)
        self.count += len(v)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """All pieces stacked into one vertex, one normal and one face array."""
        return np.vstack(self.vertices), np.vstack(self.normals), np.vstack(self.faces)


def _box(half: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    verts, norms, faces = [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            u = np.zeros(3)
            u[(axis + 1) % 3] = 1.0
            w = np.zeros(3)
            w[(axis + 2) % 3] = 1.0
            if sign < 0:
                u, w = w, u
            base = len(verts)
            for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                verts.append((n + a * u + b * w) * half)
                norms.append(n)
            faces += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return np.array(verts), np.array(norms), np.array(faces)


def _cylinder(radius: float, half: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ang = np.linspace(0, 2 * math.pi, SEGMENTS, endpoint=False)
    ring = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], axis=1)
    side_v = np.vstack([ring * radius + [0, 0, -half], ring * radius + [0, 0, half]])
    side_n = np.vstack([ring, ring])
    faces = []
    for i in range(SEGMENTS):
        j = (i + 1) % SEGMENTS
        faces += [(i, j, SEGMENTS + j), (i, SEGMENTS + j, SEGMENTS + i)]
    verts, norms = [side_v], [side_n]
    base = 2 * SEGMENTS
    for z, nz in ((-half, -1.0), (half, 1.0)):
        cap = np.vstack([[0, 0, z], ring * radius + [0, 0, z]])
        verts.append(cap)
        norms.append(np.tile([0, 0, nz], (SEGMENTS + 1, 1)))
        for i in range(SEGMENTS):
            a, b = base + 1 + i, base + 1 + (i + 1) % SEGMENTS
            faces.append((base, b, a) if nz < 0 else (base, a, b))
        base += SEGMENTS + 1
    return np.vstack(verts), np.vstack(norms), np.array(faces)


def _ellipsoid(radii: np.ndarray, rings: int = 8, segments: int = 12, z_shift: float = 0.0, cap: int = 0):
    """A UV sphere scaled to radii; cap = -1 / +1 keeps only the lower / upper half (capsule ends)."""
    lat = np.linspace(0, math.pi, rings + 1)
    if cap > 0:
        lat = np.linspace(0, math.pi / 2, rings // 2 + 1)
    elif cap < 0:
        lat = np.linspace(math.pi / 2, math.pi, rings // 2 + 1)
    lon = np.linspace(0, 2 * math.pi, segments, endpoint=False)
    la, lo = np.meshgrid(lat, lon, indexing="ij")
    unit = np.stack([np.sin(la) * np.cos(lo), np.sin(la) * np.sin(lo), np.cos(la)], axis=-1).reshape(-1, 3)
    verts = unit * radii + [0, 0, z_shift]
    norms = unit / radii
    norms /= np.linalg.norm(norms, axis=1, keepdims=True)
    faces = []
    for i in range(len(lat) - 1):
        for j in range(segments):
            a, b = i * segments + j, i * segments + (j + 1) % segments
            c, d = a + segments, b + segments
            faces += [(a, c, b), (b, c, d)]
    return verts, norms, np.array(faces)


def _capsule(radius: float, half: float):
    parts = [
        _cylinder(radius, half),
        _ellipsoid(np.array([radius] * 3), z_shift=half, cap=1),
        _ellipsoid(np.array([radius] * 3), z_shift=-half, cap=-1),
    ]
    mesh = Mesh()
    for v, n, f in parts:
        mesh.add(v, n, f)
    return mesh.arrays()


def axis_rotation(axis: str) -> np.ndarray:
    """Rotation taking local z to the part's long axis, as MJCF's zaxis does."""
    if axis == "x":
        return np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    if axis == "y":
        return np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    return np.eye(3)


def part_triangles(part: Part) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices, normals and faces of one part in its object's frame."""
    size = np.asarray(part.size, dtype=np.float64)
    if part.shape == "box":
        v, n, f = _box(size)
    elif part.shape == "cylinder":
        v, n, f = _cylinder(size[0], size[1])
    elif part.shape == "capsule":
        v, n, f = _capsule(size[0], size[1])
    elif part.shape == "sphere":
        v, n, f = _ellipsoid(np.array([size[0]] * 3))
    elif part.shape == "ellipsoid":
        v, n, f = _ellipsoid(size)
    else:
        raise ValueError(f"unknown part shape {part.shape!r}")
    rot = axis_rotation(part.axis)
    return v @ rot.T + np.asarray(part.pos), n @ rot.T, f


def placed(v: np.ndarray, n: np.ndarray, x: float, y: float, z: float, yaw: float):
    """Moves object-frame geometry to the house frame (a yaw about z, then a translation)."""
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return v @ rot.T + [x, y, z], n @ rot.T


def mesh_asset(name: str, mesh: Mesh) -> str:
    """An MJCF <mesh> element with explicit normals (so boxes keep flat faces)."""
    v, n, f = mesh.arrays()
    vs = " ".join(f"{q:.4f}" for q in v.ravel())
    ns = " ".join(f"{q:.3f}" for q in n.ravel())
    fs = " ".join(str(int(q)) for q in f.ravel())
    return f'<mesh name="{name}" vertex="{vs}" normal="{ns}" face="{fs}" inertia="shell"/>'
