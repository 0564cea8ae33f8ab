"""An evaluation over a split: episodes on N sim workers, results that survive a crash, resumable.

The output folder holds
- `run.json`: what the run is (split, dataset id, stages, backends, budgets); a folder holding another
  run is refused, and `--resume` continues only the same run;
- `episodes.jsonl`: one line per finished episode, flushed and fsynced as it finishes; a line cut by a
  crash is dropped on resume; the newest line of an episode wins, so an episode that ended as `error`
  and was rerun counts once;
- `logs/<episode>.jsonl`: the episode's events;
- `views/<episode>/<frame>.jpg` with `--views`: each panorama the agent perceived, as a strip (its
  `candidates` event names the frame), for `tsnav view`;
- `stats.json`: the VLN-CE aggregate over the episodes that ran (`status: ok`), episodes sorted by id, so
  a resumed run ends with the same numbers as an uninterrupted one; errors are counted, not scored;
  with what the reasoners cost (model calls, tokens, dollars) in all, per episode and per decision.

A `Budget` (`--max-cost-usd`, `--max-calls`) stops a run cleanly: no episode starts once this
invocation has spent it, the running ones finish and are written, and `--resume` goes on later.
"""

from __future__ import annotations

import json
import os
import queue
import threading
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tsnav.dataset.episodes import Episode, dataset_id, load_split, read_ids, select_episodes
from tsnav.evaluation import metrics
from tsnav.evaluation.episode import run_episode
from tsnav.kernel.config import TsnavConfig
from tsnav.kernel.errors import UserError
from tsnav.navigator.client import ServiceGone
from tsnav.navigator.config import NavConfig
from tsnav.world.topdown import strip_jpeg

REQUIRED = ("sim", "perception", "planner", "judge")


def _json(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))


def save_frame(out: Path, episode_id: str, frame: int, panorama: dict[str, Any]) -> None:
    """Writes one perceived panorama as `out/views/<episode>/<frame>.jpg`, a strip of its views."""
    folder = Path(out) / "views" / episode_id
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{frame}.jpg").write_bytes(strip_jpeg(panorama))


class RunFolder:
    """The output folder of one evaluation run."""

    def __init__(self, out: Path, run: dict[str, Any], resume: bool, views: bool = False):
        self.out = Path(out)
        self.episodes_file = self.out / "episodes.jsonl"
        self.logs = self.out / "logs"
        self.views = views
        self._lock = threading.Lock()
        run_file = self.out / "run.json"
        # what this run makes, abandon() may take back
        self.fresh, self._made_out = (
            not run_file.exists() and not self.episodes_file.exists(),
            not self.out.exists(),
        )
        if run_file.exists() or self.episodes_file.exists():
            if not resume:
                raise UserError(
                    f"{self.out} holds another run's results; pass --resume to continue that run, "
                    "or choose another --out"
                )
            try:
                before = json.loads(run_file.read_text())
            except (OSError, json.JSONDecodeError) as exc:
                raise UserError(f"{run_file} cannot be read ({exc}); it is not a tsnav run folder") from exc
            differ = sorted(k for k in set(run) if before.get(k) != run.get(k))
            if differ:
                raise UserError(
                    f"--resume: {self.out} holds a different run (it differs in {', '.join(differ)}); "
                    "choose another --out"
                )
        self.logs.mkdir(parents=True, exist_ok=True)
        self.run = {**before, **run} if run_file.exists() else dict(run)
        self._run_file = run_file
        self._write_run()
        self.records = self._read()

    def abandon(self) -> None:
        """Removes what this run made when no episode was written (a refused or failed start), so a
        refusal leaves no run behind; a folder that held something before is left as it was."""
        if not self.fresh or self.episodes_file.exists():
            return
        self._run_file.unlink(missing_ok=True)
        made = (self.logs, self.out / "views", self.out / "services", *([self.out] if self._made_out else []))
        for folder in made:  # a local system's logs of a failed start stay, with the folder
            if folder.is_dir() and not any(folder.iterdir()):
                folder.rmdir()

    def _write_run(self) -> None:
        tmp = self._run_file.with_name("run.json.tmp")  # atomic: a run stopped mid-write leaves no torn file
        tmp.write_text(json.dumps(self.run, indent=2, sort_keys=True) + "\n")
        tmp.replace(self._run_file)

    def note(self, key: str, value: Any) -> None:
        """Adds what is learnt once the system is up (the models and structured-output modes that will
        answer); a resumed run must find the same, or its episodes would mix two setups."""
        value = json.loads(_json(value))
        if key in self.run and self.run[key] != value:
            raise UserError(
                f"--resume: {self.out} was run with {key} {self.run[key]}, but the system now serves "
                f"{value}; choose another --out"
            )
        self.run[key] = value
        self._write_run()

    def _read(self) -> dict[str, dict[str, Any]]:
        """The newest record of each episode; a partial last line (a crash mid-write) is cut off."""
        if not self.episodes_file.exists():
            return {}
        raw = self.episodes_file.read_bytes()
        lines = raw.split(b"\n")
        good, records = 0, {}
        for line in lines:
            if not line.strip():
                good += len(line) + 1
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                break
            records[rec["episode_id"]] = rec
            good += len(line) + 1
        if good < len(raw):
            with self.episodes_file.open("r+b") as f:
                f.truncate(good)
        return records

    def done(self) -> set[str]:
        """The ids of the episodes whose newest record is ok: what a resume skips."""
        return {i for i, r in self.records.items() if r.get("status") == "ok"}

    def append(self, record: dict[str, Any]) -> None:
        """Appends a record to episodes.jsonl, flushed and fsynced, and keeps it as its episode's newest."""
        line = (_json(record) + "\n").encode()
        with self._lock:
            with self.episodes_file.open("ab") as f:
                f.write(line)
                f.flush()
                os.fsync(f.fileno())
            self.records[record["episode_id"]] = record

    def event_log(self, episode_id: str):
        """Line-buffered: `tail -f` (or a watcher) sees each event as it happens."""
        return (self.logs / f"{episode_id}.jsonl").open("w", buffering=1)

    def save_frame(self, episode_id: str, frame: int, panorama: dict[str, Any]) -> None:
        """Writes one perceived panorama as `views/<episode>/<frame>.jpg` (a strip of its views)."""
        save_frame(self.out, episode_id, frame, panorama)

    def stats(self, episode_ids: list[str]) -> dict[str, Any]:
        """The summarised records of the given episodes, in id order."""
        return summarise([self.records[i] for i in sorted(episode_ids) if i in self.records])

    def write_stats(self, episode_ids: list[str]) -> dict[str, Any]:
        """Writes the given episodes' stats to stats.json (aside, then renamed) and returns them."""
        stats = self.stats(episode_ids)
        tmp = self.out / "stats.json.tmp"
        tmp.write_text(json.dumps(stats, indent=2, sort_keys=True) + "\n")
        tmp.replace(self.out / "stats.json")
        return stats


USAGE = ("calls", "model_calls", "cache_hits", "input_tokens", "output_tokens", "fallbacks", "timeouts")
PAID = ("model_calls", "input_tokens", "output_tokens")  # what a model provider bills


def _add_usage(into: dict[str, Any], record: dict[str, Any]) -> None:
    """Adds a record's usage (the calls of an attempt a fault cut short) into `into`."""
    for key in USAGE:
        into[key] = into.get(key, 0) + record.get(key, 0)
    cost, more = into.get("cost_usd", 0.0), record.get("cost_usd", 0.0)
    into["cost_usd"] = None if cost is None or more is None else round(cost + more, 8)


def _cost(records: list[dict[str, Any]]) -> float | None:
    """Dollars spent by the records; None when any used a model without a price."""
    costs = [r.get("cost_usd", 0.0) for r in records]
    return None if None in costs else round(sum(costs), 6)


def summarise(records: list[dict[str, Any]]) -> dict[str, Any]:
    """VLN-CE aggregate of the ok records (rates as fractions 0-1), usage in all, per episode and per
    decision step, and the errors."""
    ok = [r for r in records if r.get("status") == "ok"]
    errors = [r["episode_id"] for r in records if r.get("status") != "ok"]
    out: dict[str, Any] = {"episodes": len(ok), "errors": len(errors), "error_episodes": errors}
    if ok:
        out.update(metrics.aggregate([r["metrics"] for r in ok]))
        n = len(ok)
        steps = sum(r.get("decisions", 0) for r in ok)
        for key in (*USAGE, "decisions", "stays", "backtracks", "look_arounds"):
            out[f"{key}_per_episode"] = sum(r.get(key, 0) for r in ok) / n
        for key in USAGE:
            out[f"{key}_total"] = sum(r.get(key, 0) for r in ok)
            out[f"{key}_per_step"] = out[f"{key}_total"] / steps if steps else 0.0
        cost = _cost(ok)
        out["cost_usd_total"] = cost
        out["cost_usd_per_episode"] = None if cost is None else cost / n
        out["latency_ms_per_episode"] = sum(r.get("latency_ms", 0.0) for r in ok) / n
        out["wall_s_per_episode"] = sum(r.get("wall_s", 0.0) for r in ok) / n
        out["wall_s_per_step"] = sum(r.get("wall_s", 0.0) for r in ok) / steps if steps else 0.0
    # what the run paid: every record, errors too, and the attempts faults cut short (retried_usage);
    # the figures above are the method's, from the attempts that count
    paid = [r for rec in records for r in (rec, rec.get("retried_usage") or {})]
    for key in PAID:
        out[f"{key}_spent"] = sum(r.get(key, 0) for r in paid)
    out["cost_usd_spent"] = _cost(paid)
    return out


@dataclass
class Budget:
    """What one `tsnav eval` invocation may spend; None: no limit."""

    max_cost_usd: float | None = None
    max_calls: int | None = None
    cost_usd: float = 0.0
    calls: int = 0

    def add(self, record: dict[str, Any]) -> None:
        """Counts a record's dollars and model calls against the budget."""
        self.cost_usd += record.get("cost_usd") or 0.0
        self.calls += record.get("model_calls", 0)

    def spent(self) -> str | None:
        """Why no further episode may start, or None."""
        if self.max_cost_usd is not None and self.cost_usd >= self.max_cost_usd:
            return f"spent ${self.cost_usd:.4f} of --max-cost-usd {self.max_cost_usd:g}"
        if self.max_calls is not None and self.calls >= self.max_calls:
            return f"made {self.calls} model calls of --max-calls {self.max_calls}"
        return None


def budget_for(
    cfg: TsnavConfig, backends: dict[str, str], max_cost_usd: float | None, max_calls: int | None
) -> Budget:
    """The run's budget; a dollar limit for a model-backed run needs the model's price, or it is refused."""
    model_stages = [k for k, v in backends.items() if v != "rules"]
    if max_cost_usd is not None and model_stages and cfg.llm.price(cfg.llm.model) is None:
        raise UserError(
            f"--max-cost-usd needs a price for model {cfg.llm.model!r}: add it to [llm.prices] "
            "(USD per million input and output tokens)"
        )
    return Budget(max_cost_usd, max_calls)


def choose_episodes(split: str, ids_from: Path | None = None, first: int | None = None) -> list[Episode]:
    """The split's episodes to evaluate: those an ids file lists (in its order), then the first N."""
    eps = load_split(split)
    if ids_from is not None:
        eps = select_episodes(eps, read_ids(ids_from), split)
    if first is not None:
        if first < 1:
            raise UserError("--episodes must be at least 1")
        eps = eps[:first]
    return eps


class BudgetSpent(Exception):
    """The run stopped because its budget was spent (not a failure: --resume continues it)."""


# ------------------------------------------------------------------------------------ a run's bookkeeping
def stage_backends(cfg: TsnavConfig) -> dict[str, str]:
    """The backend the configuration asks of each stage: what a run's records must be answered by."""
    return {
        "forward": cfg.planner.forward_backend,
        "now": cfg.planner.now_backend,
        "backward": cfg.judge.backend,
    }


def check_backends(want: dict[str, str], calls: list[dict[str, Any]]) -> None:
    """A running system answers with its own backends: refuse results that would be mislabelled."""
    for call in calls:
        stage, got = call.get("stage"), call.get("backend")
        if stage in want and got != want[stage]:
            raise UserError(
                f"the running {'judge' if stage == 'backward' else 'planner'} answers {stage} with the "
                f"{got!r} backend, not {want[stage]!r}: restart it with that backend, or drop --backend"
            )


def preflight(client: Any, want: dict[str, str]) -> dict[str, dict[str, Any]]:
    """Asks every model-backed service what answers each stage, before any episode runs: an endpoint
    that cannot serve (unreachable, wrong key, unknown model) or a backend other than the one asked for
    is one clear line. Returns {stage: {backend, model, structured}} for run.json."""
    facts: dict[str, dict[str, Any]] = {}
    for service, info in client.preflight().items():
        for stage, about in (info.get("stages") or {}).items():
            if stage in want:
                check_backends(want, [{"stage": stage, "backend": about.get("backend")}])
            if not about.get("ok", True):
                raise UserError(f"the {service}'s {stage} model cannot serve: {about.get('error')}")
            facts[stage] = {k: about.get(k) for k in ("backend", "model", "structured")}
    return facts


def run_label(cfg: TsnavConfig, agent: str) -> str:
    """A run's short name (the default folder's and the table's): backend and stages, or the baseline."""
    if agent != "three-step":
        return agent
    used = set(stage_backends(cfg).values())
    return "-".join([used.pop() if len(used) == 1 else "mixed", cfg.nav.stages.replace(",", "+")])


def run_manifest(split: str, episodes: list[Episode], cfg: TsnavConfig, agent: str) -> dict[str, Any]:
    """What a run is, as run.json records it and --resume compares it: split, dataset, episodes, agent,
    stages, backends, model, describer, predictor and the navigator's budgets."""
    three_step = agent == "three-step"
    return {
        "split": split,
        "dataset": dataset_id(split),
        "episodes": [e.episode_id for e in episodes],
        "agent": agent,
        "stages": cfg.nav.stages if three_step else None,
        "backends": stage_backends(cfg) if three_step else None,
        "model": cfg.llm.model or None,
        "describer": cfg.nav.describer or cfg.perception.describer,
        "predictor": cfg.perception.predictor,
        "nav": {k: v for k, v in vars(cfg.nav).items() if k not in ("stages", "describer")},
        "oracle": agent == "oracle",
    }


RETRIED_FAULTS = ("ServiceGone", "RouterLost")  # the system broke, not the episode: run it again


class _Pool:
    """One evaluation's workers: each takes the next episode not done, runs it on its own sim worker and
    writes its record; faults of the system are waited out, retried or stop the run (see evaluate)."""

    def __init__(
        self,
        services,
        folder: RunFolder,
        cfg: NavConfig,
        episodes: list[Episode],
        publish: Callable[[str, dict], None] | None,
        on_record: Callable[[dict[str, Any]], None] | None,
        wait_back_s: float,
        runner: Callable[..., tuple[dict, Any]],
        budget: Budget | None,
        retries: int,
        agent: str,
        announce: Callable[[dict[str, Any]], None] | None = None,
    ):
        self.services, self.folder, self.cfg = services, folder, cfg
        self.publish, self.on_record, self.runner = publish, on_record, runner
        self.announce = announce
        self.episodes = {e.episode_id: e for e in episodes}
        self.wait_back_s, self.retries, self.agent = wait_back_s, retries, agent
        self.budget = budget or Budget()
        self.todo: queue.Queue[Episode] = queue.Queue()
        done = folder.done()
        for ep in episodes:
            if ep.episode_id not in done:
                self.todo.put(ep)
        self.failures: list[BaseException] = []
        self.lock = threading.Lock()
        self.stopping = threading.Event()  # Ctrl-C: faults from now on are the shutdown's, not the system's
        self.tries: dict[str, int] = {}
        self.retried: dict[str, dict[str, Any]] = {}  # episode -> the usage of its attempts a fault cut short
        self.watched = hasattr(services, "wait_for")

    def services_back(self) -> bool:
        """Every service is live (waiting up to wait_back_s); else the run stops with ServiceGone."""
        if not self.watched or not self.services.wait_for(list(REQUIRED), 0.0):
            return True
        missing = self.services.wait_for(list(REQUIRED), self.wait_back_s)
        if missing and not self.stopping.is_set():
            self.failures.append(ServiceGone(missing[0], f"not back after {self.wait_back_s:.0f} s"))
        return not missing

    def run_one(self, ep: Episode, worker: int) -> dict[str, Any]:
        """The episode's record, its events written to its log (and published); a bug is an `error` record."""
        with self.folder.event_log(ep.episode_id) as log:

            def sink(event: dict[str, Any]) -> None:
                log.write(_json(event) + "\n")
                if self.publish is not None:
                    self.publish(ep.episode_id, event)

            if self.tries.get(ep.episode_id):
                sink({"type": "retry", "episode_id": ep.episode_id, "attempt": self.tries[ep.episode_id] + 1})
            frames = {"frames": self.folder.save_frame} if self.folder.views else {}
            try:
                return self.runner(
                    self.services, self.cfg, ep, worker=worker, sink=sink, agent=self.agent, **frames
                )[0]
            except Exception as exc:  # a bug in this episode: say so in its record and go on
                log.write(_json({"type": "error", "traceback": traceback.format_exc()}) + "\n")
                return {
                    "episode_id": ep.episode_id,
                    "scene": ep.scene,
                    "worker": worker,
                    "status": "error",
                    "error": f"internal {type(exc).__name__}: {exc} (traceback in logs/{ep.episode_id}.jsonl)",
                }

    def budget_spent(self) -> bool:
        """Whether the budget is spent (noted once as the run's BudgetSpent)."""
        with self.lock:
            why = self.budget.spent()
            if why is not None and not any(isinstance(f, BudgetSpent) for f in self.failures):
                self.failures.append(BudgetSpent(why))
            return why is not None

    def work(self, worker: int) -> None:
        """Episodes one after another on sim worker `worker`, until none is left or the run stops."""
        while not self.failures:  # after a failure, each worker stops once its episode is written
            if self.budget_spent():
                return
            try:
                ep = self.todo.get_nowait()
            except queue.Empty:
                return
            if not self.services_back():
                return  # not started: --resume runs it
            try:
                record = self.run_one(ep, worker)
            except BaseException as exc:  # interrupted or killed: stop, keep what is written
                self.failures.append(exc)
                return
            if not self.finish(ep, record):
                return

    def finish(self, ep: Episode, record: dict[str, Any]) -> bool:
        """Writes the record, or queues the episode again after a fault; False when the run stops."""
        fault = record.get("fault")
        if fault is not None and self.stopping.is_set():
            return False  # the shutdown broke it: abandoned, not a false error; --resume runs it
        back = record["status"] == "ok" or self.services_back()
        tries = self.tries.get(ep.episode_id, 0)
        if back and fault in RETRIED_FAULTS and tries < self.retries:
            self.tries[ep.episode_id] = tries + 1
            _add_usage(self.retried.setdefault(ep.episode_id, {}), record)
            with self.lock:
                self.budget.add(record)  # a discarded attempt's calls were made and paid all the same
            self.todo.put(ep)  # the system is whole again: the episode runs again later in this run
            return True
        if tries:
            record["attempts"] = tries + 1
            record["retried_usage"] = self.retried[ep.episode_id]
        self.folder.append(record)
        with self.lock:
            self.budget.add(record)
        if self.on_record is not None:
            self.on_record(record)
        if self.announce is not None:
            self.announce(self.progress(ep, record))
        return back  # the services stay down: the run stops, --resume goes on

    def progress(self, ep: Episode, record: dict[str, Any]) -> dict[str, Any]:
        """The run so far and the episode just written, with its goal and reference path: it has ended,
        so a watcher may show them now (PROTOCOL.md, eval/progress)."""
        s = self.folder.stats(list(self.episodes))
        scored = s.get("episodes", 0)
        episode = {k: record[k] for k in ("episode_id", "status", "metrics", "error") if k in record}
        episode.update(goal=list(ep.goal_position), reference_path=[list(p) for p in ep.reference_path])
        return {
            "total": len(self.episodes),
            "done": scored + s["errors"],
            "errors": s["errors"],
            "SR": s["SR"] if scored else None,
            "SPL": s["SPL"] if scored else None,
            "episode": episode,
        }

    def run(self, workers: list[int]) -> None:
        """A thread per sim worker until they are done; Ctrl-C lets the running episodes finish, then stops."""
        threads = [
            threading.Thread(target=self.work, args=(w,), name=f"eval-{w}", daemon=True) for w in workers
        ]
        for t in threads:
            t.start()
        try:
            for t in threads:
                while t.is_alive():
                    t.join(0.2)
        except KeyboardInterrupt as exc:  # Ctrl-C: the episodes running now finish, then the run stops
            self.stopping.set()
            self.failures.append(exc)
            for t in threads:
                t.join()


def evaluate(
    services,
    episodes: list[Episode],
    folder: RunFolder,
    cfg: NavConfig,
    parallel: int = 1,
    publish: Callable[[str, dict], None] | None = None,
    on_record: Callable[[dict[str, Any]], None] | None = None,
    wait_back_s: float = 120.0,
    runner: Callable[..., tuple[dict, Any]] = run_episode,
    budget: Budget | None = None,
    retries: int = 2,
    agent: str = "three-step",
    announce: Callable[[dict[str, Any]], None] | None = None,
    workers: list[int] | None = None,
) -> dict[str, Any]:
    """Runs the episodes not yet done, one at a time on each sim worker of `workers` (default
    0..parallel-1: a system's workers may have any ids, on several hosts), each with `agent` (the
    method, or a baseline of tsnav.navigator.baselines); returns stats.

    No episode starts while a service is missing: its worker waits up to `wait_back_s` for every
    service first. An episode ended by a lost service or router is run again once they are back, up
    to `retries` times, and only then recorded as `error`; if they do not come back the run stops (the
    rest can be run later with --resume). An episode cut short by Ctrl-C is abandoned, not recorded:
    --resume runs it. Once `budget` is spent no episode starts: BudgetSpent. Each written record is
    also given to `announce` as the run's progress (for `eval/progress` and the dashboard).
    """
    pool = _Pool(
        services,
        folder,
        cfg,
        episodes,
        publish=publish,
        on_record=on_record,
        wait_back_s=wait_back_s,
        runner=runner,
        budget=budget,
        retries=retries,
        agent=agent,
        announce=announce,
    )
    pool.run(list(workers) if workers is not None else list(range(parallel)))
    stats = folder.write_stats([e.episode_id for e in episodes])
    if pool.failures:
        raise pool.failures[0]
    return stats
