"""The weight-free predictor: candidate waypoints from the free space the depth panorama shows.

Every (downsampled) depth pixel is lifted to 3-D with the cameras' known height and field of view.
Points between 0.1 m and the agent's height are obstacles; their nearest horizontal distance per 3°
bin is the free-space profile r(θ), narrowed by a running minimum so the agent's width fits. Open
directions are the profile's peaks; each becomes a waypoint short of the obstacle (or at 3 m),
suppressed within ±21° of a better one, at most five, best first.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import maximum_filter1d, minimum_filter1d

from tsnav.services.perception.waypoints.base import (
    ANGLE_BINS,
    MAX_DISTANCE,
    MAX_WAYPOINTS,
    MIN_DISTANCE,
    Waypoint,
    WaypointPredictor,
    bin_heading,
)


class GeometricPredictor(WaypointPredictor):
    name = "geometric"

    def __init__(
        self,
        camera_height: float = 1.25,
        hfov: float = 90.0,
        agent_height: float = 1.5,
        depth_max: float = 10.0,
        stride: int = 4,
        margin: float = 0.45,
        min_open: float = 0.8,
        suppress_bins: int = 7,
        width_bins: int = 2,
    ):
        self.camera_height, self.hfov, self.agent_height = camera_height, hfov, agent_height
        self.depth_max, self.stride, self.margin, self.min_open = depth_max, stride, margin, min_open
        self.suppress_bins, self.width_bins = suppress_bins, width_bins
        self._rays: dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def _geometry(self, views: int, h: int, w: int):
        key = (views, h, w)
        if key not in self._rays:
            t = math.tan(math.radians(self.hfov) / 2)
            x = (2 * (np.arange(0, w, self.stride) + 0.5) / w - 1) * t  # right, per unit depth
            y = (1 - 2 * (np.arange(0, h, self.stride) + 0.5) / h) * t  # up
            xx, yy = np.meshgrid(x, y)
            view_angle = 2 * math.pi * np.arange(views) / views  # clockwise
            azimuth = view_angle[:, None, None] + np.arctan(xx)[None]
            bins = np.rint(azimuth / (2 * math.pi) * ANGLE_BINS).astype(int) % ANGLE_BINS
            self._rays[key] = (bins, np.sqrt(1 + xx**2)[None], yy[None])
        return self._rays[key]

    def profile(self, depth: np.ndarray) -> np.ndarray:
        """Free distance per angle bin (metres), already narrowed for the agent's width."""
        views, h, w = depth.shape
        bins, horiz, up = self._geometry(views, h, w)
        z = depth[:, :: self.stride, :: self.stride]
        height = self.camera_height + z * up
        hit = (height > 0.1) & (height < self.agent_height + 0.05) & (z < self.depth_max - 1e-3)
        dist = np.where(hit, z * horiz, np.inf)
        free = np.full(ANGLE_BINS, np.inf)
        np.minimum.at(free, bins[hit], dist[hit])
        free = np.minimum(free, self.depth_max)
        return minimum_filter1d(free, size=2 * self.width_bins + 1, mode="wrap")

    def predict(self, depth: np.ndarray, rgb: np.ndarray | None = None) -> list[Waypoint]:
        """Waypoints at the free-space profile's peaks, best first, at most MAX_WAYPOINTS; rgb is not used."""
        r = self.profile(np.asarray(depth, dtype=np.float32))
        peaks = np.flatnonzero(
            (r >= maximum_filter1d(r, size=2 * self.suppress_bins + 1, mode="wrap") - 1e-6)
            & (r >= self.min_open)
        )
        # a plateau (an open corridor) gives many equal peaks: keep its middle
        order = sorted(peaks.tolist(), key=lambda b: (-r[b], b))
        chosen: list[int] = []
        for b in order:
            if all(min((b - c) % ANGLE_BINS, (c - b) % ANGLE_BINS) > self.suppress_bins for c in chosen):
                chosen.append(b)
            if len(chosen) == MAX_WAYPOINTS:
                break
        out = []
        for b in chosen:
            distance = float(np.clip(r[b] - self.margin, MIN_DISTANCE, MAX_DISTANCE))
            out.append(
                Waypoint(
                    heading=bin_heading(b), distance=round(distance, 3), score=float(min(r[b], 10.0) / 10.0)
                )
            )
        return out
