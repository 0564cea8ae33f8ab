"""A candidate's own view: a virtual camera centred on its heading, re-projected from the panorama.

All views share the camera centre and differ by a yaw, so each output pixel's ray is looked up in the
panorama view whose centre is nearest in azimuth (at most 15° away, well inside its 90° field) through
the rotation between the two cameras: a pure homography, done for all pixels at once with one
cv2.remap over the views laid side by side. This avoids the peers' shortcut of handing the nearest
30° camera, up to 15° off-centre.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np


def candidate_view(
    panorama: np.ndarray, heading: float, hfov: float = 90.0, size: int | None = None
) -> np.ndarray:
    """The (size, size, C) image a camera with the panorama's field of view sees at `heading`.

    panorama: (views, H, W, C) with view i at i * 360/views degrees clockwise; heading clockwise-positive.
    """
    return candidate_views(panorama, [heading], hfov, size)[0]


def candidate_views(
    panorama: np.ndarray, headings: Sequence[float], hfov: float = 90.0, size: int | None = None
) -> list[np.ndarray]:
    """candidate_view at each heading, the panorama's views laid side by side once for all of them."""
    views, h, w = panorama.shape[:3]
    size = size or w
    t = math.tan(math.radians(hfov) / 2)
    xo = (2 * (np.arange(size) + 0.5) / size - 1) * t
    yo = (1 - 2 * (np.arange(size) + 0.5) / size) * t
    xx, yy = np.meshgrid(xo, yo)
    step = 2 * math.pi / views
    strip = np.concatenate(list(panorama), axis=1) if headings else None
    out = []
    for heading in headings:
        azimuth = heading + np.arctan(xx)
        k = np.rint(azimuth / step).astype(int) % views
        beta = heading - k * step  # how far the output camera is turned clockwise from view k's
        xs = xx * np.cos(beta) + np.sin(beta)
        zs = -xx * np.sin(beta) + np.cos(beta)
        u = ((xs / zs) / t + 1) * w / 2 - 0.5
        v = (1 - (yy / zs) / t) * h / 2 - 0.5
        u = np.clip(u, 0, w - 1) + k * w
        out.append(
            cv2.remap(
                strip,
                u.astype(np.float32),
                v.astype(np.float32),
                cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_REPLICATE,
            )
        )
    return out


def draw_candidates(rgb: np.ndarray, candidates: list[dict], hfov: float = 90.0) -> np.ndarray:
    """The panorama strip (view 0 in the middle) with each candidate's heading marked and labelled."""
    from tsnav.world.topdown import panorama_strip

    views, h, w = rgb.shape[:3]
    strip = panorama_strip(rgb).copy()
    gap = (strip.shape[1] - views * w) // max(views - 1, 1)
    order = [(i + views // 2 + 1) % views for i in range(views)]  # as panorama_strip lays them out
    step = 2 * math.pi / views
    t = math.tan(math.radians(hfov) / 2)
    for c in candidates:
        k = round(c["heading"] / step) % views
        x = math.tan(c["heading"] - k * step if abs(c["heading"] - k * step) < math.pi else 0.0)
        col = order.index(k) * (w + gap) + int((x / t + 1) * w / 2)
        cv2.line(strip, (col, 0), (col, h - 1), (255, 40, 40), 2, cv2.LINE_AA)
        label = f"{c['index']}: {c['distance']:.1f} m"
        cv2.putText(
            strip, label, (col + 4, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 3, cv2.LINE_AA
        )
        cv2.putText(strip, label, (col + 4, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (200, 20, 20), 1, cv2.LINE_AA)
    return strip
