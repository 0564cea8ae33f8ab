"""`tsnav bench …`: performance figures, each reported against a baseline from the same run."""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

app = typer.Typer(help="Measure performance (figures for docs/BENCHMARKS.md).", no_args_is_help=True)
console = Console()


def _machine() -> dict:
    return {"cpu_count": os.cpu_count(), "platform": platform.platform()}


def _figures(title: str) -> Table:
    """A figure / value / same-run baseline table, the shape every benchmark reports in."""
    table = Table(title=title)
    table.add_column("figure")
    table.add_column("value", justify="right")
    table.add_column("baseline / note")
    return table


def _write(result: dict, path: Path | None) -> None:
    if path:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(result, indent=2))
        console.print(f"wrote {path}")


@app.command("all")
def all_benchmarks(
    out: Path = typer.Option(Path("runs/bench"), "--out", help="Folder for each benchmark's JSON and log."),
) -> None:
    """Every benchmark in turn (sim, fabric, waypoints, step, dashboard, scale, llm), each its own process
    with settings that fit the suite in about 15 minutes on two cores; says how long each took.

    Example: [bold]tsnav bench all --out runs/bench[/] (then copy what you keep into docs/bench/)
    """
    from tsnav.bench.suite import run_suite

    t0 = time.monotonic()
    with console.status("benchmarking") as status:
        ran = run_suite(out, say=lambda s: status.update(f"running tsnav {s}"))
    table = Table(title=f"tsnav bench all ({time.monotonic() - t0:.0f} s in all, figures in {out})")
    for column in ("benchmark", "seconds", "result"):
        table.add_column(column)
    for r in ran:
        result = "not run" if r.code is None else "ok" if r.code == 0 else f"exit {r.code}"
        table.add_row(r.name, f"{r.seconds:.0f}", f"{result} {r.note}".strip())
    console.print(table)
    if any(r.code not in (0, None) for r in ran):
        raise typer.Exit(1)


@app.command("sim")
def sim(
    scene: int = typer.Option(2000, help="House seed for the panorama, action and geodesic figures."),
    rounds: int = typer.Option(
        15, min=3, help="Interleaved rounds per rendering variant (medians reported)."
    ),
    json_out: Path | None = typer.Option(None, "--json", help="Also write the figures to this JSON file."),
) -> None:
    """Panorama rendering, low-level actions, geodesic queries and house generation.

    Example: [bold]tsnav bench sim --rounds 20 --json runs/bench_sim.json[/]
    """
    from tsnav.bench.sim import run_sim_bench

    with console.status("benchmarking") as status:
        result = run_sim_bench(scene, rounds, progress=lambda stage: status.update(f"benchmarking {stage}"))
    result["machine"] = _machine()
    p, a, g, h = result["panorama"], result["actions"], result["geodesic"], result["generation"]
    table = _figures(f"tsnav bench sim (house {p['house']}: {p['rooms']} rooms, {p['objects']} objects)")
    ms = p["ms"]
    table.add_row(
        "panorama, 12 RGB + 12 depth + segmentation",
        f"{ms['tsnav']:.1f} ms",
        f"bare MuJoCo loop {ms['bare']:.1f} ms (ratio {p['ratio_vs_bare']:.2f})",
    )
    table.add_row(
        "panorama without segmentation",
        f"{ms['tsnav_no_seg']:.1f} ms",
        f"bare {ms['bare_no_seg']:.1f} ms (ratio {p['ratio_vs_bare_no_seg']:.2f})",
    )
    table.add_row(
        "same house, one geom per part",
        f"{ms['unmerged']:.1f} ms",
        f"merged meshes are {p['merging_speedup']:.2f}x faster "
        f"({p['drawn_geoms_unmerged']} vs {p['drawn_geoms_rgb_pass']} drawn geoms)",
    )
    table.add_row("with shadows", f"{ms['shadows']:.1f} ms", f"{p['shadow_cost']:.1f}x the default")
    m = p["multisample"]
    table.add_row(
        f"{m['other']} samples per pixel",
        f"{ms['multisample_other']:.1f} ms",
        f"{m['other_ratio']:.2f}x the default's {m['default']} (sim.sensors.multisample)",
    )
    gl = p["gl"]
    table.add_row(
        "rendered by",
        gl["renderer"],
        f"{gl['vendor']}, OpenGL {gl['version']} ({gl['platform']}, LP_NUM_THREADS {gl['rasteriser_threads']})",
    )
    table.add_row(
        "low-level action with collision check",
        f"{a['us_per_action']:.0f} us",
        f"one bare mj_collision {a['us_bare_collision_query']:.0f} us",
    )
    table.add_row(
        "geodesic query (field built)",
        f"{g['us_per_query']:.0f} us",
        f"field build {g['ms_field_build']:.1f} ms; batched {g['us_per_query_batched']:.2f} us/point",
    )
    table.add_row(
        "house generation",
        f"{h['ms_generate_median']:.0f} ms",
        f"max {h['ms_generate_max']:.0f} ms over {h['houses']}; compile {h['ms_compile_median']:.0f} ms, "
        f"grid {h['ms_grid_median']:.0f} ms",
    )
    console.print(table)
    _write(result, json_out)


@app.command("step")
def step(
    episodes: int = typer.Option(3, min=1, help="val_seen episodes to run (every decision step counts)."),
    json_out: Path | None = typer.Option(None, "--json", help="Also write the figures to this JSON file."),
) -> None:
    """One decision step broken into render, driving, transport, waypoint prediction, description,
    planner, judge and the navigator's own time, with the offline `rules` reasoner (no model time).

    Example: [bold]tsnav bench step --episodes 3 --json runs/bench_step.json[/]
    """
    from tsnav.bench.step import PARTS, run_step_bench

    with console.status("benchmarking") as status:
        result = run_step_bench(episodes, progress=lambda s: status.update(f"benchmarking {s}"))
    result["machine"] = _machine()
    m, c, b = (result[v]["median_ms"] for v in ("shipped", "carried", "baseline"))
    title = f"tsnav bench step ({result['shipped']['steps']} steps of {episodes} val_seen episodes, one host)"
    table = _figures(title)
    for part in PARTS:
        table.add_row(
            part,
            f"{m[part]:.1f} ms",
            f"carried {c[part]:.1f} ms; baseline (carried, segmentation rendered) {b[part]:.1f} ms",
        )
    table.add_row(
        "the whole step (median)",
        f"{m['step']:.1f} ms",
        f"carried {c['step']:.1f} ms, baseline {b['step']:.1f} ms (ratios {result['step_ratio']:.2f}, "
        f"{result['carried_ratio']:.2f}); target under {result['target_ms']:.0f} ms; the parts' medians "
        "need not add up to it",
    )
    link = {v: result[v]["link_mb"] for v in ("shipped", "carried", "baseline")}
    table.add_row(
        "bytes on the navigator's link per step",
        f"{link['shipped']['median']:.3f} MB (max {link['shipped']['max']:.3f})",
        f"carried {link['carried']['median']:.2f} MB, baseline {link['baseline']['median']:.2f} MB; "
        f"target under {result['link_target_mb']} MB",
    )
    console.print(table)
    _write(result, json_out)


@app.command("dashboard")
def dashboard(
    episodes: int = typer.Option(4, min=1, help="val_seen episodes per evaluation."),
    rounds: int = typer.Option(2, min=1, help="Alternating (without, with) rounds."),
    json_out: Path | None = typer.Option(None, "--json", help="Also write the figures to this JSON file."),
) -> None:
    """What watching costs: the same episodes evaluated through a local system without the dashboard
    and with it (and a page reading its pushes and pictures), alternately.

    Example: [bold]tsnav bench dashboard --episodes 4 --rounds 2 --json runs/bench_dashboard.json[/]
    """
    from tsnav.bench.dashboard import run_dashboard_bench

    with console.status("benchmarking") as status:
        result = run_dashboard_bench(episodes, rounds, progress=lambda s: status.update(f"benchmarking {s}"))
    result["machine"] = _machine()
    table = _figures(f"tsnav bench dashboard ({episodes} val_seen episodes x {rounds} rounds, one host)")
    table.add_row(
        "dashboard CPU during an evaluation",
        f"{100 * result['dashboard_cpu_share_of_a_core']:.1f} % of a core",
        f"{100 * result['dashboard_cpu_share_of_system']:.1f} % of the whole system's CPU time",
    )
    table.add_row(
        "evaluation wall time with the dashboard",
        f"x {result['eval_wall_with_over_without']:.3f}",
        "against the same episodes without it, alternating in the same run",
    )
    table.add_row(
        "panoramas drawn / dropped",
        f"{result['pictures_drawn']} / {result['panoramas_dropped']}",
        f"{result['page_pushes']} pushes read by the page",
    )
    console.print(table)
    _write(result, json_out)


@app.command("fabric")
def fabric(
    episode: str = typer.Option("val_unseen:0", help="Episode whose start pose is observed (SPLIT:ID)."),
    rounds: int = typer.Option(20, min=3, help="Timed rounds per figure (medians reported)."),
    json_out: Path | None = typer.Option(None, "--json", help="Also write the figures to this JSON file."),
) -> None:
    """What the Zenoh fabric costs: a panorama through the sim service, the protocol against raw zenoh,
    and the sim's step time with a tap running. Starts its own router and sim service on free ports.

    Example: [bold]tsnav bench fabric --rounds 30 --json docs/bench/fabric.json[/]
    """
    from tsnav.bench.fabric import run_fabric_bench

    with console.status("benchmarking") as status:
        result = run_fabric_bench(
            episode, rounds, progress=lambda stage: status.update(f"benchmarking {stage}")
        )
    result["machine"] = _machine()
    p, q, t = result["panorama"], result["protocol"], result["tap"]
    table = _figures("tsnav bench fabric (one host, loopback)")
    table.add_row(
        "panorama observation through the sim service",
        f"{p['ms_through_sim_service']:.1f} ms",
        f"rendered in-process {p['ms_rendered_in_process']:.1f} ms "
        f"(transport adds {100 * p['transport_overhead']:.0f} %)",
    )
    table.add_row(
        f"tsnav request, {q['payload_bytes'] / 1e6:.1f} MB observation, as the sim serves a frame",
        f"{q['ms_tsnav_request']:.2f} ms",
        f"raw zenoh get of the same bytes {q['ms_raw_zenoh_get']:.2f} ms "
        f"(protocol adds {100 * q['protocol_overhead']:.0f} %; shared memory, this host)",
    )
    table.add_row(
        "the same from a FrameBuffer (bus.shared_memory off)",
        f"{q['ms_tsnav_request_inline']:.2f} ms",
        f"the same get (protocol adds {100 * q['inline_overhead']:.0f} %)",
    )
    table.add_row(
        "the same, a fresh frame per reply (a client on another host)",
        f"{q['ms_tsnav_request_fresh_frame']:.2f} ms",
        f"the same get (protocol adds {100 * q['fresh_frame_overhead']:.0f} %)",
    )
    table.add_row(
        "sim step (act round trip) with tap --hz on poses",
        f"{t['ms_step_with_tap_hz']:.3f} ms",
        f"without the tap {t['ms_step_alone']:.3f} ms (ratio {t['ratio']:.2f})",
    )
    console.print(table)
    _write(result, json_out)


@app.command("waypoints")
def waypoints(
    split: str = typer.Option("val_unseen", help="Split whose houses give the panoramas."),
    predictor: list[str] = typer.Option(
        ["geometric", "learned"], "--predictor", "-p", help="Predictors to score."
    ),
    per_house: int = typer.Option(20, min=1, help="Panoramas per house (at distinct nav-graph nodes)."),
    threads: int = typer.Option(2, min=1, help="CPU threads for the learned predictor."),
    json_out: Path | None = typer.Option(None, "--json", help="Also write the figures to this JSON file."),
) -> None:
    """Score waypoint predictors against the nav graph with CWP's metrics (Δ, |Δ|, %Open, d_C, d_H)
    and their CPU latency per panorama, on the same panoramas.

    Example: [bold]tsnav bench waypoints --split val_unseen --json docs/bench/waypoints.json[/]
    """
    from tsnav.services.perception.core import make_predictor
    from tsnav.training.waypoints.evaluate import evaluate

    predictors = {name: make_predictor(name, threads) for name in predictor}
    with console.status("rendering and scoring") as status:
        result = evaluate(
            predictors, split, per_house, progress=lambda done, total: status.update(f"house {done}/{total}")
        )
    result["machine"] = _machine()
    table = Table(
        title=f"tsnav bench waypoints: {result['panoramas']} panoramas in {result['houses']} {split} houses"
    )
    for col in ("predictor", "Δ", "|Δ|", "%Open", "d_C (m)", "d_H (m)", "ms / panorama"):
        table.add_column(col, justify="right")
    for name, m in result["predictors"].items():
        table.add_row(
            name,
            f"{m['delta']:+.2f}",
            f"{m['abs_delta']:.2f}",
            f"{100 * m['open']:.1f}",
            f"{m['d_c']:.2f}",
            f"{m['d_h']:.2f}",
            f"{m['latency_ms']:.1f}",
        )
    console.print(table)
    _write(result, json_out)


@app.command("llm")
def llm(
    concurrency: str = typer.Option("1,2,4", "--concurrency", help="Levels to measure, comma-separated."),
    episodes: int = typer.Option(4, "--episodes", min=1, help="Episodes per level (the first of --split)."),
    split: str = typer.Option("val_seen", "--split", help="Split the episodes come from."),
    gguf: str = typer.Option("", "--gguf", help="Model file; default: the packaged Gemma 3 270M."),
    json_out: Path | None = typer.Option(None, "--json", help="Also write the figures to this JSON file."),
) -> None:
    """Episodes per minute of the full protocol through a real local llama.cpp server, at each
    concurrency (engines, planner and judge workers, episodes at once), against concurrency 1.

    Needs the `llm` extra (pip install -e ".[llm]"). Example: [bold]tsnav bench llm --concurrency 1,2[/]
    """
    from tsnav.bench.llm import run_llm_bench

    levels = _counts("--concurrency", concurrency, "1,2,4")
    with console.status("benchmarking") as status:
        result = run_llm_bench(levels, episodes, split, gguf, say=lambda text: status.update(text))
    result["machine"] = _machine()
    table = _figures(f"tsnav bench llm: {episodes} {split} episodes, {result['model']}")
    for r in result["levels"]:
        note = f"{r['vs_concurrency_1']:.2f}x concurrency 1" if r["vs_concurrency_1"] else "-"
        table.add_row(
            f"concurrency {r['concurrency']}: episodes / minute",
            f"{r['episodes_per_min']:.2f}",
            f"{note}; {r['model_calls']} model calls, {r['errors']} errors, {r['wall_s']:.0f} s",
        )
    console.print(table)
    _write(result, json_out)


def _counts(option: str, text: str, example: str) -> tuple[int, ...]:
    """A comma-separated list of counts of at least 1, or a one-line error naming the option."""
    from tsnav.kernel.errors import UserError

    try:
        counts = tuple(int(c) for c in text.split(",") if c.strip())
    except ValueError:
        raise UserError(f"{option} {text!r} must be integers, e.g. {example}") from None
    if not counts or min(counts) < 1:
        raise UserError(f"{option} needs counts of at least 1")
    return counts


@app.command("scale")
def scale(
    workers: str = typer.Option(
        "1,2,3", "--workers", help="Sim workers on one host at each point, comma-separated (1 is always run)."
    ),
    episodes: int = typer.Option(
        6, min=1, help="val_seen episodes per point (the first N, the same at each)."
    ),
    max_steps: int = typer.Option(8, "--max-steps", min=1, help="Look-now decisions an episode may take."),
    hosts: bool = typer.Option(
        True, "--hosts/--no-hosts", help="Also the two simulated hosts' points (network namespaces, root)."
    ),
    rate_mbit: float = typer.Option(100.0, "--rate-mbit", min=0.1, help="The shaped hosts' link rate."),
    plot: Path | None = typer.Option(None, "--plot", help="Also draw measured against ideal (PNG)."),
    json_out: Path | None = typer.Option(None, "--json", help="Also write the figures to this JSON file."),
) -> None:
    """Episodes per minute against the number of sim workers, with the ideal line (n x the one-worker
    rate of the same run): one host with 1..n workers (and 2 workers with 2 perceptions), then two
    simulated hosts (their links as they are, then shaped, with perception fetching each panorama and
    with the navigator carrying it). Prints how busy the cores were at each point.

    Example: [bold]tsnav bench scale --json docs/bench/scale.json --plot docs/images/scale.png[/]
    """
    from tsnav.bench.scale import plot as draw
    from tsnav.bench.scale import run_scale_bench

    counts = _counts("--workers", workers, "1,2,3")
    with console.status("benchmarking") as status:
        result = run_scale_bench(
            counts,
            episodes,
            max_steps,
            hosts,
            rate_mbit,
            progress=lambda s: status.update(f"benchmarking {s}"),
        )
    result["machine"] = _machine()
    table = _figures(
        f"tsnav bench scale: {episodes} {result['split']} episodes a point, at most {max_steps} decisions each"
    )
    for p in result["points"]:
        if p.get("skipped"):
            table.add_row(p["name"], "skipped", p["skipped"])
            continue
        link = f"; {p['link_mb']:.1f} MB over the hosts' links" if "link_mb" in p else ""
        table.add_row(
            f"{p['name']}: episodes / minute",
            f"{p['episodes_per_min']:.1f}",
            f"ideal {p['ideal_episodes_per_min']:.1f} (efficiency {p['efficiency']:.2f}); "
            f"{p['episodes']} episodes, {p['errors']} errors, {p['wall_s']:.1f} s, "
            f"{p['cores_busy']:.2f} cores busy{link}",
        )
    table.add_row(
        "the cores' ceiling: episodes / minute",
        f"{result['cpu_ceiling_episodes_per_min']:.1f}",
        f"{result['cores']} cores busy at the one-worker point's CPU seconds per episode",
    )
    console.print(table)
    console.print(result["note"])
    if plot:
        draw(result, plot)
        console.print(f"wrote {plot}")
    _write(result, json_out)
