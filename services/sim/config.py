"""Simulator settings. Defaults match VLN-CE's habitat configuration (see docs/ARCHITECTURE.md)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class AgentConfig:
    radius: float = 0.1
    height: float = 1.5
    camera_height: float = 1.25
    forward_step: float = 0.25  # metres per MOVE_FORWARD
    turn_angle: float = 15.0  # degrees per TURN_LEFT / TURN_RIGHT


@dataclass(frozen=True)
class SensorConfig:
    views: int = 12  # panorama views, 360 / views degrees apart, clockwise from straight ahead
    hfov: float = 90.0
    rgb_size: int = 224
    depth_size: int = 256
    segmentation_size: int = 128  # the perception service needs labels per bearing, not per pixel
    depth_max: float = 10.0
    shadows: bool = False  # about 5x the render cost for a little realism
    segmentation: bool = True


@dataclass(frozen=True)
class SimConfig:
    agent: AgentConfig = AgentConfig()
    sensors: SensorConfig = SensorConfig()
    grid_resolution: float = 0.05  # navigable-floor raster, metres per cell
