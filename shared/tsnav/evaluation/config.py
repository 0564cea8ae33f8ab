"""Evaluation settings, the `[eval]` section: how an evaluation rides out faults, and what it keeps."""

from __future__ import annotations

from dataclasses import dataclass

from tsnav.kernel.fields import setting


@dataclass(frozen=True)
class EvalConfig:
    """The `[eval]` section: how an evaluation rides out faults of the system it runs on, what it keeps."""

    retries: int = setting(
        "runs of an episode again after a fault (a service or the router lost), once every service is back,"
        " before it is recorded as an error",
        2,
    )
    wait_back_s: float = setting(
        "how long an evaluation waits for a lost service to come back before it stops (--resume goes on)",
        120.0,
    )
    views: bool = setting(
        "keep each panorama the agent perceived as views/<episode>/<frame>.jpg in the run folder, for "
        "tsnav view (about 0.1 MB a decision; --views)",
        False,
    )
