"""Simulator settings, the `[sim]` section of the configuration. Defaults match VLN-CE's habitat setup."""

from __future__ import annotations

from dataclasses import dataclass

from tsnav.kernel.fields import setting


@dataclass(frozen=True)
class AgentConfig:
    radius: float = setting("agent cylinder radius, metres", 0.1)
    height: float = setting("agent cylinder height, metres", 1.5)
    camera_height: float = setting("camera height above the floor, metres", 1.25)
    forward_step: float = setting("metres per MOVE_FORWARD", 0.25)
    turn_angle: float = setting("degrees per TURN_LEFT / TURN_RIGHT", 15.0)


@dataclass(frozen=True)
class SensorConfig:
    views: int = setting("panorama views, 360/views degrees apart, clockwise from straight ahead", 12)
    hfov: float = setting("horizontal field of view of each view, degrees", 90.0)
    rgb_size: int = setting("RGB width and height, pixels", 224)
    depth_size: int = setting("depth width and height, pixels (the render resolution)", 256)
    segmentation_size: int = setting("segmentation width and height, pixels", 128)
    depth_max: float = setting("depth is clipped to this, metres", 10.0)
    shadows: bool = setting("render shadows (about 50x the cost with every room light casting)", False)
    segmentation: bool = setting("render the segmentation view (object and room ids)", True)
    multisample: int = setting(
        "samples per pixel of the RGB-D render (multisample antialiasing). 4, MuJoCo's default, is what "
        "every shipped model was fitted on and every result measured with; 0 renders none, as habitat-sim's "
        "sensors do, in x 0.54 of the time on a CPU (its development results: docs/RESULTS.md)",
        4,
    )
    rasteriser_threads: int = setting(
        "threads of Mesa's CPU rasteriser (llvmpipe, Mesa's LP_NUM_THREADS) when no GPU renders; -1: one "
        "more than the CPUs (a panorama in x 0.90-0.93 of the time on two cores); 0: Mesa's one per CPU. "
        "LP_NUM_THREADS in the environment wins; it applies from a process's first GL context on",
        -1,
    )

    def __post_init__(self) -> None:
        """ValueError naming the first key that cannot be rendered (the loader says which file)."""
        for key in ("views", "rgb_size", "depth_size", "segmentation_size"):
            if getattr(self, key) < 1:
                raise ValueError(f"sim.sensors.{key} must be at least 1, not {getattr(self, key)}")
        if not 0 < self.hfov < 180:
            raise ValueError(f"sim.sensors.hfov must be between 0 and 180 degrees, not {self.hfov}")
        if not self.depth_max > 0:
            raise ValueError(f"sim.sensors.depth_max must be positive, not {self.depth_max}")
        if not 0 <= self.multisample <= 16:
            raise ValueError(f"sim.sensors.multisample must be 0-16 samples, not {self.multisample}")
        if self.rasteriser_threads < -1:
            raise ValueError(
                f"sim.sensors.rasteriser_threads must be -1, 0 or a thread count, not {self.rasteriser_threads}"
            )


@dataclass(frozen=True)
class SimConfig:
    agent: AgentConfig = AgentConfig()
    sensors: SensorConfig = SensorConfig()
    grid_resolution: float = setting("navigable-floor raster, metres per cell (at most 0.05)", 0.05)
    workers: int = setting("independent worlds the sim service runs, each one episode at a time", 1)
    jpeg: bool = setting("send RGB as JPEG per view (for thin links) instead of raw", False)
    jpeg_quality: int = setting("JPEG quality 1-100 when jpeg is on", 90)
    compress: bool = setting(
        "send depth, segmentation and raw RGB zstd-compressed (lossless) to other hosts: a panorama "
        "4.2 MB -> about 0.4 MB for about 10 ms of packing; for thin links (this host's clients still "
        "get them through shared memory, unpacked)",
        False,
    )
    first_worker: int = setting(
        "id of this service's first worker; -1: the lowest ids no other sim in the namespace serves "
        "(asked on the bus at start), so sims on several hosts add workers",
        -1,
    )
    publish_panorama: bool = setting(
        "publish every observed panorama on sim/<worker>/panorama for taps", True
    )
    scenes_dir: str = setting(
        "folder of house files (NAME.json) a reset may name by NAME; empty: seeds and inline houses only", ""
    )
