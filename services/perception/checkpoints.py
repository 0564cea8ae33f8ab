"""What perception's trained models (tagger, segmenter, waypoint predictor) share: float16 weights files with a format number, read back with one clear error for a missing, unreadable or stale file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from torch import nn


def save_half(path: Path, model: nn.Module, fmt: int, **fields: Any) -> None:
    """Write the model's state in float16 with the format number and the given fields, each tensor in
    the usual layout whatever memory format the model ran in (the segmenter fits channels-last)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {
        k: (v.half() if v.is_floating_point() else v).contiguous() for k, v in model.state_dict().items()
    }
    torch.save({"format": fmt, "state_dict": state, **fields}, path)


def read_checkpoint(path: Path, fmt: int, error: type[Exception], what: str, how_to_train: str) -> dict:
    """The weights file's contents; ``error`` when it is missing, unreadable or of another format."""
    path = Path(path)
    if not path.is_file():
        raise error(
            f"{what} weights not found at {path}; train them with {how_to_train} or use the semantic describer"
        )
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # any unreadable file is the same error to the caller
        raise error(f"{what} weights at {path} are unreadable: {e}") from e
    if ckpt.get("format") != fmt:
        raise error(f"{what} weights at {path} have format {ckpt.get('format')}, need {fmt}")
    return ckpt


def restore(model: nn.Module, ckpt: dict) -> nn.Module:
    """The model with the checkpoint's weights back in float32, in eval mode."""
    model.load_state_dict(
        {k: v.float() if v.is_floating_point() else v for k, v in ckpt["state_dict"].items()}
    )
    return model.eval()
