"""The waypoint predictor interface, CWP's heatmap conventions, and ground truth from the nav graph.

Conventions (as CWP): a waypoint's heading is relative to the agent, in radians, clockwise-positive
(view 0 straight ahead, view 3 to the right); distances are metres, 0.25–3.0. The heatmap has 120
angle bins of 3° (bin 0 straight ahead, increasing clockwise) by 12 distance bins, bin k at
(k + 1) × 0.25 m.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from tsnav.kernel.protocol import wrap

ANGLE_BINS = 120
DISTANCE_BINS = 12
DISTANCE_STEP = 0.25
MAX_WAYPOINTS = 5
MIN_DISTANCE, MAX_DISTANCE = 0.25, 3.0


class PanoramaMismatch(ValueError):
    """A panorama this predictor cannot read: another size than its weights were trained on."""


@dataclass(frozen=True)
class Waypoint:
    heading: float  # radians, clockwise-positive, relative to the agent's heading, in [-pi, pi)
    distance: float  # metres
    score: float

    def offset(self) -> np.ndarray:
        """(forward, right) in metres: CWP's (cos θ · r, sin θ · r) with θ clockwise."""
        return np.array([math.cos(self.heading) * self.distance, math.sin(self.heading) * self.distance])


class WaypointPredictor(ABC):
    """Proposes at most MAX_WAYPOINTS navigable waypoints from one panorama."""

    name: str = "predictor"

    @abstractmethod
    def predict(self, depth: np.ndarray, rgb: np.ndarray | None = None) -> list[Waypoint]:
        """depth: (12, H, W) metres along each view's optical axis; rgb: (12, h, w, 3) uint8 or None."""


def angle_bin(heading: float) -> int:
    """Nearest of the 120 angle bins for a clockwise-positive relative heading."""
    return round((heading % (2 * math.pi)) / (2 * math.pi) * ANGLE_BINS) % ANGLE_BINS


def bin_heading(b: int) -> float:
    """The clockwise-positive relative heading of an angle bin, in [-pi, pi)."""
    return wrap(b * 2 * math.pi / ANGLE_BINS)


def relative(agent_xy: np.ndarray, agent_heading: float, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points -> (clockwise-positive relative headings, distances) from an agent pose.

    The agent's heading is anticlockwise from +x (the world convention), so clockwise-relative is
    the agent heading minus the bearing.
    """
    d = np.asarray(points, dtype=np.float64).reshape(-1, 2) - np.asarray(agent_xy)[None]
    bearing = np.arctan2(d[:, 1], d[:, 0])
    rel = (agent_heading - bearing + math.pi) % (2 * math.pi) - math.pi
    return rel, np.linalg.norm(d, axis=1)


def to_world(agent_xy: np.ndarray, agent_heading: float, heading: float, distance: float) -> np.ndarray:
    """A relative waypoint back to a world point."""
    bearing = agent_heading - heading
    return np.asarray(agent_xy) + distance * np.array([math.cos(bearing), math.sin(bearing)])
