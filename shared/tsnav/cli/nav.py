"""`tsnav nav` (one episode, narrated) and `tsnav eval` (a split, scored): the navigator's commands."""

from __future__ import annotations

import json
import time
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from tsnav.dataset.episodes import SPLITS
from tsnav.kernel.errors import UserError

console = Console()

SPLIT_HELP = f"One of: {', '.join(SPLITS)}."
STAGES_HELP = "now | forward,now | forward,now,backward (the full protocol)."
BACKEND_HELP = "Reasoner for all three stages when this command starts the system: rules or openai."
CACHE_HELP = "MLLM response cache: off, record, or replay (rerun with zero model calls)."


CONNECT_HELP = (
    "Router of a running system, e.g. tcp/10.0.0.2:7447 (repeatable; sets bus.connect): it must answer, "
    "no system is started here instead."
)


def _config(
    config: str | None,
    overrides: list[str],
    stages: str | None,
    backend: str | None,
    cache: str | None,
    describer: str | None = None,
    connect: list[str] | None = None,
):
    from tsnav.kernel.config import load
    from tsnav.ops.secure import as_role

    flags: dict[str, Any] = {}
    if stages is not None:
        flags["nav.stages"] = stages
    if backend is not None:
        if backend not in ("rules", "openai"):
            raise UserError(f"unknown backend {backend!r} (rules, openai)")
        flags.update(
            {"planner.forward_backend": backend, "planner.now_backend": backend, "judge.backend": backend}
        )
    if cache is not None:
        if cache not in ("off", "record", "replay"):
            raise UserError(f"unknown cache mode {cache!r} (off, record, replay)")
        flags["llm.cache"] = cache
    if describer is not None:
        flags["nav.describer"] = describer
    if connect:
        flags["bus.connect"] = tuple(connect)
    cfg = as_role(load(config, overrides, flags=flags), "evaluator")  # it scores: ground truth
    try:
        cfg.nav.stage_set()
    except ValueError as exc:
        raise UserError(f"--stages {cfg.nav.stages!r}: {exc}") from exc
    return cfg


def _say(text: str) -> None:
    console.print(f"[dim]{text}[/]")


def _metrics_table(rows: list[tuple[str, dict[str, Any]]], title: str) -> Table:
    table = Table(title=title)
    table.add_column("run")
    for name in ("episodes", "TL", "NE", "nDTW", "OSR", "SR", "SPL", "SDTW"):
        table.add_column(name, justify="right")
    for label, s in rows:
        if not s.get("episodes"):
            table.add_row(label, "0", *["-"] * 7)
            continue
        table.add_row(
            label,
            str(s["episodes"]),
            f"{s['TL']:.2f}",
            f"{s['NE']:.2f}",
            *(f"{100 * s[k]:.1f}" for k in ("nDTW", "OSR", "SR", "SPL", "SDTW")),
        )
    return table


# ---------------------------------------------------------------------------------------------- nav
def _narrate(event: dict[str, Any]) -> None:
    kind = event["type"]
    if kind == "plan":
        console.print("[bold]plan[/]")
        for i, s in enumerate(event["sub_instructions"]):
            marks = f"  [dim]({', '.join(s['landmarks'])})[/]" if s["landmarks"] else ""
            console.print(f"  {i + 1}. {s['text']}{marks}")
    elif kind == "decision":
        console.print(f"[cyan]now[/] sub-goal {event['sub_goal'] + 1}: {event['thought']}")
    elif kind == "verdict":
        applied = (
            event["applied"]
            if event["applied"] == event["decision"]
            else f"{event['decision']} -> {event['applied']}"
        )
        console.print(
            f"[magenta]backward[/] {applied} (confidence {event['confidence']}): {event['reasoning']}"
        )
    elif kind == "skill" and event["skill"] in ("backtrack", "look_around"):
        console.print(f"[yellow]{event['skill']}[/]")
    elif kind == "escalation":
        console.print(f"[yellow]{event['skill']} budget spent: {event['to']}[/]")
    elif kind == "result":
        console.print(f"[bold]{event['end']}[/] after {event['decisions']} decisions")


def nav(
    instruction: str | None = typer.Argument(None, help="The instruction (omit with --episode)."),
    scene: str | None = typer.Option(
        None,
        "--scene",
        help="House seed, or a house file (as `tsnav scene show` writes it) read here and sent to the sim.",
    ),
    start: str | None = typer.Option(
        None, "--start", help="X,Y,HEADING (m, m, degrees anticlockwise from +x); default: the living room."
    ),
    episode: str | None = typer.Option(
        None, "--episode", help="A benchmark episode, SPLIT:ID (id or index)."
    ),
    stages: str | None = typer.Option(None, "--stages", help=STAGES_HELP),
    backend: str | None = typer.Option(None, "--backend", help=BACKEND_HELP),
    cache: str | None = typer.Option(None, "--cache", help=CACHE_HELP),
    out: Path | None = typer.Option(
        None, "--out", help="Folder for the episode's files (default runs/nav-ID)."
    ),
    connect: list[str] = typer.Option([], "--connect", help=CONNECT_HELP),
    config: str | None = typer.Option(None, "--config", help="TOML configuration file."),
    overrides: list[str] = typer.Option([], "--set", help="section.key=value, e.g. nav.max_steps=30."),
) -> None:
    """Navigate one episode, printing the plan, each decision and verdict, and the metrics.

    Examples: [bold]tsnav nav --episode val_unseen:3[/] ·
    [bold]tsnav nav "Walk into the kitchen and stop at the fridge." --scene 2003[/]
    """
    from tsnav.dataset.episodes import find_episode
    from tsnav.evaluation.episode import FAULTS, score, spec_of
    from tsnav.evaluation.evaluate import check_backends, preflight, save_frame, stage_backends
    from tsnav.navigator.loop import EpisodeSpec, Navigator
    from tsnav.ops.run_system import named_router, service_only, system_for_run
    from tsnav.services.sim.scenes import is_seed, load_scene, parse_pose

    if (instruction is None) == (episode is None):
        raise UserError("give an instruction with --scene, or --episode SPLIT:ID (not both)")
    cfg = _config(config, overrides, stages, backend, cache, connect=connect)
    ep = None
    if episode is not None:
        ep = find_episode(episode)
        spec = spec_of(ep)
    else:
        if scene is None:
            raise UserError("an instruction needs --scene SEED (a house seed, e.g. 2003)")
        spec = EpisodeSpec(f"nav-{int(time.time())}", scene, None, 0.0, instruction)
        if not is_seed(scene):  # a house file here: checked here, and sent to the sim as its contents
            spec = replace(spec, house=load_scene(scene).to_dict())
        if start is not None:
            x, y, h = parse_pose(start)
            spec = replace(spec, start_position=(x, y), start_heading=h)
    folder = out or Path("runs") / f"nav-{spec.episode_id}"
    folder.mkdir(parents=True, exist_ok=True)
    console.print(f"[bold]{spec.episode_id}[/] in scene {spec.scene}: {spec.instruction}")
    events: list[dict[str, Any]] = []
    keys = service_only([*(o.partition("=")[0] for o in overrides), *(["llm.cache"] if cache else [])])
    with system_for_run(
        cfg, 1, _say, log_dir=folder / "services", required=named_router(cfg, connect), service_keys=keys
    ) as client:

        def sink(event: dict[str, Any]) -> None:
            events.append(event)
            client.publish(spec.episode_id, event)
            _narrate(event)

        preflight(client, stage_backends(cfg))
        worker = client.worker_ids[0]
        navigator = Navigator(client, cfg.nav, worker, sink, lambda *frame: save_frame(folder, *frame))
        try:
            result = navigator.run(spec)
            check_backends(stage_backends(cfg), result.calls)
            record: dict[str, Any] = {"episode_id": spec.episode_id, "end": result.end, **result.usage()}
            path = client.trajectory(worker)["positions"]
            if ep is not None:
                scored, path = score(client, worker, ep, result.stopped)
                record.update(status="ok", metrics=scored)
                client.announce(_progress_of(ep, record))
        except FAULTS as exc:
            raise UserError(f"the episode ended with an error: {exc}") from exc
    with (folder / "events.jsonl").open("w") as f:
        for e in events:
            f.write(json.dumps(e, default=str) + "\n")
    (folder / "record.json").write_text(json.dumps(record, indent=2, default=str) + "\n")
    _draw_map(folder / "map.png", spec.scene, path, ep)
    if ep is not None:
        console.print(_metrics_table([(spec.episode_id, {"episodes": 1, **record["metrics"]})], "metrics"))
    console.print(f"files in {folder}: events.jsonl, record.json, map.png, views/ (tsnav view {folder})")


def _progress_of(ep, record: dict[str, Any]) -> dict[str, Any]:
    """`eval/progress` for one scored benchmark episode: a dashboard then shows its outcome."""
    m = record["metrics"]
    episode = {"episode_id": ep.episode_id, "status": "ok", "metrics": m, "goal": list(ep.goal_position)}
    episode["reference_path"] = [list(p) for p in ep.reference_path]
    return {
        "run": "tsnav nav",
        "split": ep.split,
        "total": 1,
        "done": 1,
        "errors": 0,
        **{k: m[k] for k in ("SR", "SPL")},
        "episode": episode,
    }


def _draw_map(path: Path, scene, executed, ep) -> None:
    import cv2
    import numpy as np

    from tsnav.services.sim.scenes import load_scene
    from tsnav.world.topdown import draw_house

    canvas = draw_house(load_scene(scene), ppm=50)
    if ep is not None:
        canvas.polyline(np.asarray(ep.reference_path), (60, 170, 60), 4)
        gx, gy = ep.goal_position
        u, v = canvas.px(gx, gy)
        cv2.circle(canvas.image, (u, v), int(3.0 * canvas.ppm), (60, 170, 60), 1, cv2.LINE_AA)
    pts = np.asarray(executed, dtype=float)
    canvas.polyline(pts, (220, 60, 40), 2)
    if len(pts):
        canvas.agent(pts[-1, 0], pts[-1, 1], 0.0, (220, 60, 40))
    cv2.imwrite(str(path), canvas.bgr())


# ---------------------------------------------------------------------------------------------- eval
def evaluate(
    split: str = typer.Option(..., "--split", help=SPLIT_HELP),
    episodes: int | None = typer.Option(None, "--episodes", help="Only the first N episodes of the split."),
    ids_from: Path | None = typer.Option(
        None,
        "--ids-from",
        help="Only the episodes whose ids this file lists (one per line, # comments), in its order.",
    ),
    stages: str | None = typer.Option(None, "--stages", help=STAGES_HELP),
    backend: str | None = typer.Option(None, "--backend", help=BACKEND_HELP),
    cache: str | None = typer.Option(None, "--cache", help=CACHE_HELP),
    agent: str = typer.Option(
        "three-step", "--agent", help="three-step (the method), or the baselines random and oracle."
    ),
    out: Path | None = typer.Option(None, "--out", help="Output folder (default runs/SPLIT-STAGES-BACKEND)."),
    parallel: int | None = typer.Option(
        None,
        "--parallel",
        min=1,
        max=64,
        help="Episodes at once, one sim worker each (default: every worker of a running system, on "
        "every host; 1 for a system started for the run).",
    ),
    resume: bool = typer.Option(
        False, "--resume", help="Continue the run in --out, skipping finished episodes."
    ),
    max_cost_usd: float | None = typer.Option(
        None,
        "--max-cost-usd",
        min=0,
        help="Start no episode once this run has spent this (needs [llm.prices]).",
    ),
    max_calls: int | None = typer.Option(
        None, "--max-calls", min=0, help="Start no episode once this run has made this many model calls."
    ),
    views: bool = typer.Option(
        False,
        "--views",
        help="Keep each perceived panorama in the run folder (views/), for tsnav view (eval.views).",
    ),
    connect: list[str] = typer.Option([], "--connect", help=CONNECT_HELP),
    config: str | None = typer.Option(None, "--config", help="TOML configuration file."),
    overrides: list[str] = typer.Option([], "--set", help="section.key=value, e.g. nav.max_steps=30."),
) -> None:
    """Evaluate the navigator on a split with VLN-CE metrics: episodes.jsonl, stats.json, a table.

    Example: [bold]tsnav eval --split val_unseen --stages forward,now,backward --out runs/full[/]
    """
    from tsnav.evaluation.evaluate import (
        BudgetSpent,
        RunFolder,
        budget_for,
        choose_episodes,
        preflight,
        run_label,
        run_manifest,
        stage_backends,
    )
    from tsnav.evaluation.evaluate import evaluate as run_eval
    from tsnav.navigator import baselines
    from tsnav.ops.run_system import named_router, service_only, system_for_run

    sets = overrides + (["eval.views=true"] if views else [])
    cfg = _config(config, sets, stages, backend, cache, connect=connect)
    if agent not in baselines.AGENTS:
        raise UserError(f"unknown agent {agent!r} ({', '.join(baselines.AGENTS)})")
    eps = choose_episodes(split, ids_from, episodes)
    backends = stage_backends(cfg)
    label = run_label(cfg, agent)
    folder_path = out or Path("runs") / f"{split}-{label}"
    run = run_manifest(split, eps, cfg, agent)
    budget = budget_for(cfg, backends, max_cost_usd, max_calls)
    folder = RunFolder(folder_path, run, resume, views=cfg.eval.views)
    done = folder.done()
    todo = len([e for e in eps if e.episode_id not in done])
    console.print(
        f"[bold]{agent}[/] on {run['dataset']}: {len(eps)} episodes ({len(eps) - todo} done), "
        f"stages {run['stages']}, backends {backends}, describer {run['describer']}, out {folder_path}"
    )
    t0 = time.monotonic()
    stopped = None
    keys = service_only([*(o.partition("=")[0] for o in sets), *(["llm.cache"] if cache else [])])
    with (
        _abandoned_on_failure(folder),
        system_for_run(
            cfg,
            parallel,
            _say,
            log_dir=folder_path / "services",
            required=named_router(cfg, connect),
            service_keys=keys,
        ) as client,
        _progress_bar() as progress,
    ):
        if agent == "three-step":
            folder.note("llm", preflight(client, backends))
            if run["describer"] == "segmenter" and client.segmenter_reading is not None:
                folder.note("segmenter", client.segmenter_reading)  # how the served describer reads
        task = progress.add_task(split, total=len(eps), completed=len(eps) - todo, sr="-", spl="-", errors=0)
        on_record = _on_record(progress, task, folder, run, backends if agent == "three-step" else None)
        try:
            stats = run_eval(
                client,
                eps,
                folder,
                cfg.nav,
                publish=client.publish,
                on_record=on_record,
                agent=agent,
                budget=budget,
                retries=cfg.eval.retries,
                wait_back_s=cfg.eval.wait_back_s,
                announce=lambda p: client.announce({"run": str(folder_path), "split": split, **p}),
                workers=client.worker_ids,
            )
        except BudgetSpent as exc:
            stopped, stats = str(exc), folder.write_stats(run["episodes"])
    console.print(_metrics_table([(label, stats)], f"{split} ({run['dataset']})"))
    if stopped:
        console.print(f"[yellow]stopped: {stopped}[/]; `--resume` runs the rest")
    if stats["errors"]:
        console.print(
            f"[red]{stats['errors']} episode(s) ended with an error[/]: {', '.join(stats['error_episodes'])}"
        )
    console.print(f"{time.monotonic() - t0:.0f} s · results in {folder_path}/stats.json and episodes.jsonl")


@contextmanager
def _abandoned_on_failure(folder):
    """A run that fails before its first episode is written leaves no run folder behind (a refused
    system, a missing service, Ctrl-C while it starts): `RunFolder.abandon`."""
    try:
        yield
    except BaseException:
        folder.abandon()
        raise


def _progress_bar() -> Progress:
    """The evaluation's bar, with the running SR, SPL and errors."""
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("SR {task.fields[sr]}  SPL {task.fields[spl]}  errors {task.fields[errors]}"),
        TimeElapsedColumn(),
        console=console,
    )


def _on_record(progress: Progress, task, folder, run: dict[str, Any], backends: dict[str, str] | None):
    """What each written record does: check it ran on the backends asked for (the method's runs), then
    move the bar on with the running figures."""
    from tsnav.evaluation.evaluate import check_backends

    def on_record(record: dict[str, Any]) -> None:
        if backends is not None and record.get("status") == "ok":
            check_backends(backends, [{"stage": k, "backend": v} for k, v in record["backends"].items()])
        s = folder.stats(run["episodes"])
        progress.update(
            task,
            advance=1,
            sr=f"{100 * s['SR']:.1f}" if s.get("episodes") else "-",
            spl=f"{100 * s['SPL']:.1f}" if s.get("episodes") else "-",
            errors=s["errors"],
        )

    return on_record


# ---------------------------------------------------------------------------------------------- report
def report(
    folders: list[Path] = typer.Argument(..., help="Run folders written by tsnav eval."),
    out: Path | None = typer.Option(None, "--out", help="Also write the markdown table to this file."),
    plot: Path | None = typer.Option(None, "--plot", help="Write a bar chart of SR, SPL and nDTW (PNG)."),
    plots: Path | None = typer.Option(
        None,
        "--plots",
        help="Write metrics.png, sr_by_length.png (SR by path length) and calls_tokens.png "
        "(calls and tokens per episode) into this folder; the last two read each run's episodes.jsonl.",
    ),
) -> None:
    """Several evaluation runs side by side: a markdown table (like the paper's) and charts.

    Example: [bold]tsnav report runs/now runs/forward-now runs/full --plots docs/images/ablation[/]
    """
    from rich.markup import escape

    from tsnav.evaluation.report import bar_chart, markdown, read_run, write_plots

    runs = [read_run(f) for f in folders]
    text = markdown(runs)
    print(text, end="")
    if out is not None:
        out.write_text(text)
    if plot is not None:
        bar_chart(runs, plot)
        console.print(f"[dim]chart: {escape(str(plot))}[/]")
    if plots is not None:
        drawn = write_plots(runs, plots)
        for path in drawn.written:
            console.print(f"[dim]plot: {escape(str(path))}[/]")
        for note in drawn.notes:
            console.print(f"[yellow]note:[/] {escape(note)}")
