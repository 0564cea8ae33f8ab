"""Simulator settings, the `[sim]` section of the configuration. Defaults match VLN-CE's habitat setup."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


def _help(text: str, default: Any) -> Any:
    return field(default=default, metadata={"help": text})


@dataclass(frozen=True)
class AgentConfig:
    radius: float = _help("agent cylinder radius, metres", 0.1)
    height: float = _help("agent cylinder height, metres", 1.5)
    camera_height: float = _help("camera height above the floor, metres", 1.25)
    forward_step: float = _help("metres per MOVE_FORWARD", 0.25)
    turn_angle: float = _help("degrees per TURN_LEFT / TURN_RIGHT", 15.0)


@dataclass(frozen=True)
class SensorConfig:
    views: int = _help("panorama views, 360/views degrees apart, clockwise from straight ahead", 12)
    hfov: float = _help("horizontal field of view of each view, degrees", 90.0)
    rgb_size: int = _help("RGB width and height, pixels", 224)
    depth_size: int = _help("depth width and height, pixels (the render resolution)", 256)
    segmentation_size: int = _help("segmentation width and height, pixels", 128)
    depth_max: float = _help("depth is clipped to this, metres", 10.0)
    shadows: bool = _help("render shadows (about 50x the cost with every room light casting)", False)
    segmentation: bool = _help("render the segmentation view (object and room ids)", True)


@dataclass(frozen=True)
class SimConfig:
    agent: AgentConfig = AgentConfig()
    sensors: SensorConfig = SensorConfig()
    grid_resolution: float = _help("navigable-floor raster, metres per cell (at most 0.05)", 0.05)
    workers: int = _help("independent worlds the sim service runs, each one episode at a time", 1)
    jpeg: bool = _help("send RGB as JPEG per view (for thin links) instead of raw", False)
    jpeg_quality: int = _help("JPEG quality 1-100 when jpeg is on", 90)
    publish_panorama: bool = _help("publish every observed panorama on sim/<worker>/panorama for taps", True)
    scenes_dir: str = _help(
        "folder of house files (NAME.json) a reset may name by NAME; empty: seeds and inline houses only", ""
    )
