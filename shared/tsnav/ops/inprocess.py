"""The services' cores called directly in this process, with the same methods as `SystemClient`.

For unit tests of the loop and for profiling it: the same SimWorker, Perception, Planner and Judge that
the services run, minus the transport. Evaluations (`tsnav nav`, `tsnav eval`) always go over Zenoh.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from tsnav.kernel import protocol
from tsnav.kernel.config import TsnavConfig


class InProcessServices:
    def __init__(self, cfg: TsnavConfig | None = None, workers: int = 1):
        from tsnav.services.judge.core import Judge
        from tsnav.services.perception.core import Perception
        from tsnav.services.planner.core import Planner
        from tsnav.services.sim.core import SimWorker

        cfg = cfg or TsnavConfig()
        self.sims = [SimWorker(w, cfg.sim) for w in range(workers)]
        self.worker_ids = list(range(workers))
        self.perception_describer: str | None = cfg.perception.describer  # as SystemClient's, known here
        self.segmentation: bool | None = None
        # one thread per worker, as in the sim service: an EGL context works only on its own thread
        self._threads = [ThreadPoolExecutor(1, f"sim-worker-{w}") for w in range(workers)]
        self.perception = Perception(cfg.perception, cfg.llm)
        self.planner = Planner(cfg.planner, cfg.llm)
        self.judge = Judge(cfg.judge, cfg.llm)
        self.events: list[dict[str, Any]] = []
        self.progress: list[dict[str, Any]] = []

    def close(self) -> None:
        """Closes each sim worker on its own thread, then shuts that thread down."""
        for sim, thread in zip(self.sims, self._threads, strict=True):
            thread.submit(sim.close).result()
            thread.shutdown()

    def _seeing(self, panorama: bool) -> dict[str, Any]:
        """As SystemClient._seeing."""
        return {
            "panorama": panorama,
            **({} if self.segmentation is None else {"segmentation": self.segmentation}),
        }

    def _sim(self, worker: int, op: str, msg: dict[str, Any]) -> dict[str, Any]:
        reply = self._threads[worker].submit(self.sims[worker].handle, op, msg).result()
        return protocol.unpacked(reply)

    def reset(self, worker: int, episode: dict[str, Any], panorama: bool = True) -> dict[str, Any]:
        """As SystemClient.reset, on an in-process sim worker."""
        return self._sim(worker, "reset", {"episode": episode, **self._seeing(panorama)})

    def move_to(self, worker: int, heading: float, distance: float, panorama: bool = True) -> dict[str, Any]:
        """As SystemClient.move_to, on an in-process sim worker."""
        msg = {"move_to": {"heading": float(heading), "distance": float(distance)}, **self._seeing(panorama)}
        return self._sim(worker, "act", msg)

    def action(self, worker: int, name: str, panorama: bool = False) -> dict[str, Any]:
        """As SystemClient.action, on an in-process sim worker."""
        return self._sim(worker, "act", {"action": name, **self._seeing(panorama)})

    def trajectory(self, worker: int) -> dict[str, Any]:
        """As SystemClient.trajectory, on an in-process sim worker."""
        return self._sim(worker, "trajectory", {})

    def geodesic(self, worker: int, goal, positions: np.ndarray | None = None) -> np.ndarray:
        """As SystemClient.geodesic, on an in-process sim worker."""
        msg: dict[str, Any] = {"goal": [float(goal[0]), float(goal[1])]}
        if positions is not None:
            msg["positions"] = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        return self._sim(worker, "geodesic", msg)["distances"]

    def candidates(
        self,
        panorama: dict[str, Any],
        describer: str = "",
        calls: list[dict[str, Any]] | None = None,
        views: bool = True,
    ) -> list[dict[str, Any]]:
        """As SystemClient.candidates, from the in-process Perception (the panorama is at hand)."""
        msg: dict[str, Any] = {"panorama": panorama, **({} if views else {"views": "none"})}
        if describer:
            msg["describer"] = describer
        reply = self.perception.candidates(msg)
        if calls is not None and reply.get("caption_call"):
            calls.append(reply["caption_call"])
        return reply["candidates"]

    def pixels(self, panorama: dict[str, Any]) -> dict[str, Any]:
        """As SystemClient.pixels: in-process observations always carry them."""
        return panorama

    def forward(self, instruction: str, candidates: list[dict[str, Any]] | None = None) -> dict[str, Any]:
        """As SystemClient.forward, from the in-process Planner."""
        return self.planner.forward({"instruction": instruction, "candidates": candidates or []})

    def now(self, **fields: Any) -> dict[str, Any]:
        """As SystemClient.now, from the in-process Planner."""
        return self.planner.now(fields)

    def backward(self, **fields: Any) -> dict[str, Any]:
        """As SystemClient.backward, from the in-process Judge."""
        return self.judge.backward(fields)

    def publish(self, episode_id: str, event: dict[str, Any]) -> None:
        """Keeps the event in `events` for a test to read; nothing is published."""
        self.events.append(event)

    def announce(self, progress: dict[str, Any]) -> None:
        """Keeps an evaluation's progress in `progress` for a test to read; nothing is published."""
        self.progress.append(progress)
