"""Perception settings, the `[perception]` section of the configuration."""

from __future__ import annotations

from dataclasses import dataclass

from tsnav.kernel.fields import setting


@dataclass(frozen=True)
class PerceptionConfig:
    predictor: str = setting(
        "waypoint predictor: learned (CWP-style, shipped weights) or geometric (no weights)", "learned"
    )
    describer: str = setting(
        "candidate descriptions: segmenter (a per-pixel model over the panorama's RGB-D only), semantic "
        "(the sim's segmentation + depth: privileged, named so in every result), tagger (a model over "
        "the view), mllm (view captions from the [llm] endpoint), none",
        "segmenter",
    )
    segmenter_mirror: bool = setting(
        "the segmenter also reads each view mirrored and averages the two (held-out mIoU 0.580 -> 0.591, "
        "twice its model time: about 35 ms more per panorama here, two threads); false for speed",
        True,
    )
    segmenter_groups: bool = setting(
        "the segmenter's group reader reads each object group again as a whole (class probabilities, "
        "size, height, width, colour, room): a group it is sure is wall or nothing is dropped, one it is "
        "sure is another category renamed (near objects' precision against semantic 0.68 -> 0.77); "
        "false: the per-pixel classes alone",
        True,
    )
    view_size: int = setting("width and height of each candidate's view, pixels", 224)
    view_jpeg: bool = setting("send candidate views as JPEG instead of raw RGB", False)
    threads: int = setting("CPU threads a learned predictor may use", 2)
    caption_max_tokens: int = setting(
        "answer length limit of one candidate's caption in the mllm describer's one call per step", 96
    )
    concurrency: int = setting(
        "requests served at once; 0: llm.concurrency with the mllm describer, else 1 (CPU-bound)", 0
    )
    inbox: int = setting("requests waiting beyond those being served; more are answered busy at once", 64)
