"""The dashboard's settings, the `[dashboard]` section."""

from __future__ import annotations

from dataclasses import dataclass

from tsnav.kernel.fields import setting


@dataclass(frozen=True)
class DashboardConfig:
    """The `[dashboard]` section: where the page is served and how much it takes from the bus."""

    host: str = setting("address the page is served on (127.0.0.1: this host only)", "127.0.0.1")
    port: int = setting("TCP port of the page (0: any free one, printed at start)", 8765)
    frame_hz: float = setting(
        "panoramas turned into pictures per second at most; the newer one wins, older ones are dropped",
        4.0,
    )
    push_hz: float = setting("updates pushed to each open page per second at most", 4.0)
    max_episodes: int = setting("episodes kept for the page; the oldest ended ones go first", 200)

    def __post_init__(self) -> None:
        """ValueError naming the first key that cannot be used (the loader says which file)."""
        if not 0 <= self.port <= 65535:
            raise ValueError(f"dashboard.port must be 0-65535, not {self.port}")
        for key in ("frame_hz", "push_hz"):
            if not getattr(self, key) > 0:
                raise ValueError(f"dashboard.{key} must be positive, not {getattr(self, key)}")
        if self.max_episodes < 1:
            raise ValueError(f"dashboard.max_episodes must be at least 1, not {self.max_episodes}")
