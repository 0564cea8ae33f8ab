"""tsnav.bench.scale: the ideal line and the efficiency of each point, the chart of them, and the
command run end to end at its smallest."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import cv2
import pytest

from tsnav.bench.scale import cpu_ceiling, figures, plot
from tsnav.ops import netns


def point(workers: int, hosts: int, episodes: int, wall_s: float, **more) -> dict:
    return {"name": f"{workers} on {hosts}", "workers": workers, "hosts": hosts, "episodes": episodes,
            "wall_s": wall_s, **more}  # fmt: skip


def test_the_ideal_line_is_n_times_the_one_worker_rate_and_efficiency_is_measured_over_ideal():
    out = figures(
        [
            point(1, 1, 6, 12.0),  # 30 episodes a minute
            point(2, 1, 6, 8.0),  # 45
            point(3, 1, 6, 12.0),  # 30: no faster than one worker
            point(2, 2, 6, 5.0, link="veth"),  # 72: better than ideal is reported as it is
            {**point(2, 2, 0, 0.0), "skipped": "network namespaces need root and iproute2"},
        ]
    )
    assert [p.get("episodes_per_min") for p in out] == [30.0, 45.0, 30.0, 72.0, None]
    assert [p.get("ideal_episodes_per_min") for p in out] == [30.0, 60.0, 90.0, 60.0, None]
    assert [p.get("efficiency") for p in out] == [1.0, 0.75, 0.333, 1.2, None]
    assert out[3]["link"] == "veth" and out[4]["skipped"]  # the rest of a point is kept


def test_the_ideal_line_comes_from_the_one_host_one_worker_point_wherever_it_is_listed():
    out = figures([point(2, 1, 4, 6.0), point(1, 2, 4, 6.0), point(1, 1, 4, 12.0)])
    assert [p["ideal_episodes_per_min"] for p in out] == [40.0, 20.0, 20.0]


def test_the_cores_ceiling_is_every_core_busy_at_the_one_worker_cpu_time_per_episode():
    points = [point(2, 1, 6, 8.0, cpu_s=10.0), point(1, 1, 6, 12.0, cpu_s=18.0)]  # 3 CPU s an episode
    assert cpu_ceiling(points, cores=2) == 40.0  # 2 CPU s a second / 3 per episode, a minute


def test_no_ideal_line_without_a_measured_one_worker_point():
    with pytest.raises(ValueError, match="one-worker"):
        figures([point(2, 1, 4, 6.0), {**point(1, 1, 0, 0.0), "skipped": "not asked"}])


def test_the_chart_draws_every_measured_point(tmp_path):
    points = figures([point(1, 1, 6, 12.0), point(2, 1, 6, 8.0), point(2, 2, 6, 9.0), point(2, 2, 6, 25.0)])
    points.append({"name": "skipped", "workers": 2, "hosts": 2, "skipped": "not asked"})
    result = {"points": points, "cores": 2, "episodes": ["a"] * 6, "cpu_ceiling_episodes_per_min": 40.0}
    plot(result, tmp_path / "scale.png")
    img = cv2.imread(str(tmp_path / "scale.png"))
    assert img is not None and img.shape[1] >= 640


@pytest.mark.slow
def test_bench_scale_reports_every_point_against_the_ideal_line(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "tsnav", "bench", "scale", "--workers", "2", "--episodes", "2",
         "--max-steps", "2", "--json", str(tmp_path / "s.json"), "--plot", str(tmp_path / "s.png")],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")},
    )  # fmt: skip
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    result = json.loads((tmp_path / "s.json").read_text())
    assert result["cores"] == os.cpu_count() and "flattens" in result["note"]
    assert result["cpu_ceiling_episodes_per_min"] > 0
    points = result["points"]
    shape = [(p["workers"], p["hosts"], p["sims"], p["perception_instances"]) for p in points]
    assert shape == [(1, 1, 1, 1), (2, 1, 1, 1), (2, 1, 1, 2), (2, 1, 2, 2), *[(2, 2, 2, 2)] * 3]
    one = points[0]["episodes_per_min"]
    for p in points:
        if p.get("skipped"):  # only the simulated hosts' points, and only without root
            assert p["hosts"] == 2 and not netns.available()
            continue
        assert p["episodes"] == 2 and p["errors"] == 0 and p["decisions"] > 0
        assert p["wall_s"] > 0 and p["episodes_per_min"] > 0 and p["cpu_s"] > 0
        assert p["ideal_episodes_per_min"] == pytest.approx(p["workers"] * one, rel=1e-3)
        assert p["efficiency"] == pytest.approx(p["episodes_per_min"] / p["ideal_episodes_per_min"], rel=1e-2)
        assert set(p["ran_on_workers"]) <= set(range(p["workers"]))
    if netns.available():  # a carried panorama crosses the shaped links, a fetched one stays on its host
        fetched, carried = points[-2], points[-1]
        assert fetched["perception_fetches"] and not carried["perception_fetches"]
        assert carried["link_mb"] > 10 * max(fetched["link_mb"], 0.1)
    assert cv2.imread(str(tmp_path / "s.png")) is not None
