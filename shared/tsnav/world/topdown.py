"""Top-down maps and panorama strips as images, for people (docs, `tsnav scene show`, episode logs)."""

from __future__ import annotations

import math

import cv2
import numpy as np

from tsnav.kernel import protocol
from tsnav.world.house import House

ROOM_TINT: dict[str, tuple[int, int, int]] = {  # RGB
    "living_room": (250, 226, 190),
    "kitchen": (205, 235, 205),
    "dining_room": (245, 210, 210),
    "bedroom": (205, 220, 245),
    "bathroom": (200, 240, 240),
    "office": (230, 215, 240),
    "hallway": (228, 228, 228),
    "laundry": (240, 240, 200),
}


class MapCanvas:
    """A pixel canvas over the house outline, `ppm` pixels per metre, north up."""

    def __init__(self, house: House, ppm: int = 60, margin: float = 0.4):
        self.house, self.ppm, self.margin = house, ppm, margin
        o = house.outline
        self.width = int((o.width + 2 * margin) * ppm)
        self.height = int((o.depth + 2 * margin) * ppm)
        self.image = np.full((self.height, self.width, 3), 255, np.uint8)

    def px(self, x: float, y: float) -> tuple[int, int]:
        """The (column, row) pixel of a house-frame point."""
        o = self.house.outline
        return (
            round((x - o.x0 + self.margin) * self.ppm),
            round((o.y1 - y + self.margin) * self.ppm),
        )

    def rect(self, x0, y0, x1, y1, colour, thickness=-1) -> None:
        """Draws an axis-aligned rectangle given in metres; thickness -1 fills it."""
        cv2.rectangle(self.image, self.px(x0, y1), self.px(x1, y0), colour, thickness, cv2.LINE_AA)

    def text(
        self, x: float, y: float, label: str, scale: float = 0.4, colour=(20, 20, 20), bold: int = 1
    ) -> None:
        """Writes a label centred on a house-frame point."""
        (tw, th), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, scale, bold)
        u, v = self.px(x, y)
        cv2.putText(
            self.image,
            label,
            (u - tw // 2, v + th // 2),
            cv2.FONT_HERSHEY_SIMPLEX,
            scale,
            colour,
            bold,
            cv2.LINE_AA,
        )

    def polyline(self, pts: np.ndarray, colour, thickness: int = 2) -> None:
        """Draws a path through house-frame points; nothing for fewer than two."""
        if len(pts) < 2:
            return
        p = np.array([self.px(x, y) for x, y in pts[:, :2]], np.int32)
        cv2.polylines(self.image, [p], False, colour, thickness, cv2.LINE_AA)

    def agent(self, x: float, y: float, heading: float, colour=(30, 90, 220)) -> None:
        """Draws the agent as a disc with an arrow along its heading."""
        u, v = self.px(x, y)
        r = max(int(0.18 * self.ppm), 4)
        cv2.circle(self.image, (u, v), r, colour, -1, cv2.LINE_AA)
        tip = self.px(x + 0.45 * math.cos(heading), y + 0.45 * math.sin(heading))
        cv2.arrowedLine(self.image, (u, v), tip, colour, 2, cv2.LINE_AA, tipLength=0.4)

    def bgr(self) -> np.ndarray:
        """A copy of the RGB image in BGR order, for cv2.imwrite."""
        return self.image[..., ::-1].copy()


def draw_house(house: House, ppm: int = 60, labels: bool = True) -> MapCanvas:
    """Rooms tinted by type and labelled, walls, doorways, and every object's footprint."""
    c = MapCanvas(house, ppm)
    for room in house.rooms:
        r = room.rect
        c.rect(r.x0, r.y0, r.x1, r.y1, ROOM_TINT.get(room.type, (235, 235, 235)))
    for obj in house.objects:
        if obj.z > 0.3 and obj.on is None:  # wall-mounted: drawn as a tick on the wall
            continue
        hw, hd = obj.width / 2, obj.depth / 2
        cs, sn = math.cos(obj.yaw), math.sin(obj.yaw)
        corners = [
            (obj.x + cs * a - sn * b, obj.y + sn * a + cs * b)
            for a, b in ((-hw, -hd), (hw, -hd), (hw, hd), (-hw, hd))
        ]
        pts = np.array([c.px(*p) for p in corners], np.int32)
        fill = (215, 200, 180) if obj.category != "rug" else (235, 220, 200)
        cv2.fillPoly(c.image, [pts], fill, cv2.LINE_AA)
        cv2.polylines(c.image, [pts], True, (120, 100, 80), 1, cv2.LINE_AA)
    for wall in house.walls:
        t = max(int(wall.thickness * ppm), 2)
        cv2.line(c.image, c.px(wall.x0, wall.y0), c.px(wall.x1, wall.y1), (40, 40, 40), t)
    for door in house.doors:
        hw = door.width / 2
        a, b = (
            ((door.x - hw, door.y), (door.x + hw, door.y))
            if door.axis == "x"
            else ((door.x, door.y - hw), (door.x, door.y + hw))
        )
        cv2.line(
            c.image,
            c.px(*a),
            c.px(*b),
            ROOM_TINT["hallway"] if door.kind == "opening" else (170, 120, 60),
            max(int(0.22 * ppm), 3),
        )
    if labels:
        for obj in house.objects:
            if obj.category == "rug" or (obj.z > 0.3 and obj.on is None):
                continue
            c.text(obj.x, obj.y, obj.category.replace("_", " "), 0.3, (70, 50, 30))
        for room in house.rooms:
            cx, cy = room.rect.centre
            c.text(cx, cy + 0.35, room.name.upper(), 0.5, (0, 0, 0), 2)
    return c


def panorama_strip(rgb: np.ndarray, gap: int = 2) -> np.ndarray:
    """The views side by side, view 0 (straight ahead) in the middle, as a person turning would see."""
    n = rgb.shape[0]
    order = [(i + n // 2 + 1) % n for i in range(n)]  # left to right: anticlockwise-most first
    h, w = rgb.shape[1:3]
    strip = np.full((h, n * w + (n - 1) * gap, 3), 255, np.uint8)
    for k, i in enumerate(order):
        strip[:, k * (w + gap) : k * (w + gap) + w] = rgb[i]
    return strip


def panorama_rgb(panorama: dict) -> np.ndarray:
    """The views of a protocol panorama map as RGB uint8 (views, H, W, 3): `rgb`, or each `rgb_jpeg`
    decoded (the sim sends JPEG views when `sim.jpeg` is on); ValueError for anything else."""
    if "rgb" in panorama:
        rgb = np.asarray(panorama["rgb"])
        if rgb.dtype != np.uint8 or rgb.ndim != 4 or not rgb.shape[0] or rgb.shape[3] != 3:
            raise ValueError(f"a panorama's rgb must be uint8 (views, H, W, 3), not {rgb.dtype} {rgb.shape}")
        return rgb
    views = panorama.get("rgb_jpeg")
    if not isinstance(views, list) or not views or not all(isinstance(v, bytes | bytearray) for v in views):
        raise ValueError("a panorama needs rgb or rgb_jpeg (a JPEG per view)")
    try:
        return protocol.unjpeg_views([bytes(v) for v in views])
    except protocol.ProtocolError as exc:
        raise ValueError(str(exc)) from exc


STRIP_VIEW_PX = 160  # each view's side in a strip picture: 12 views make a 1942-pixel strip
STRIP_GAP = 2


def strip_jpeg(panorama: dict, view_px: int | None = STRIP_VIEW_PX, quality: int = 80) -> bytes:
    """The panorama map as one JPEG strip, for pages (see `views_strip_jpeg`); ValueError for a map that
    is no panorama."""
    return views_strip_jpeg(panorama_rgb(panorama), view_px, quality)


def views_strip_jpeg(rgb: np.ndarray, view_px: int | None = STRIP_VIEW_PX, quality: int = 80) -> bytes:
    """RGB views (views, H, W, 3) as one JPEG strip in `panorama_strip` order, each scaled to `view_px`
    or at its own size with None (a recording's picture)."""
    small = (
        rgb
        if view_px is None
        else np.stack([cv2.resize(v, (view_px, view_px), interpolation=cv2.INTER_AREA) for v in rgb])
    )
    ok, data = cv2.imencode(
        ".jpg", panorama_strip(small, STRIP_GAP)[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality]
    )
    if not ok:
        raise ValueError("the panorama strip could not be encoded as JPEG")
    return data.tobytes()


def strip_place(heading: float, views: int = 12, hfov_deg: float = 90.0) -> tuple[int, float]:
    """Where a heading (radians clockwise of the agent's) falls in a `panorama_strip`: the slot (left to
    right) of the view nearest it, and its place across that view, 0 (left edge) to 1 (right edge)."""
    step = 2 * math.pi / views
    nearest = round(heading / step) % views
    off = math.atan2(math.sin(heading - nearest * step), math.cos(heading - nearest * step))
    across = 0.5 + 0.5 * math.tan(off) / math.tan(math.radians(hfov_deg) / 2)
    return (nearest - (views // 2 + 1)) % views, min(max(across, 0.0), 1.0)
