"""Run the three-step navigator on one benchmark episode over a tsnav system of real processes.

`tsnav.ops.local` starts a router and the four services on a free port (what `tsnav nav` does when no
system is running); the navigator talks to them over Zenoh only, and the evaluator scores the
executed path afterwards.
"""

from tsnav.dataset.episodes import find_episode
from tsnav.evaluation.episode import run_episode
from tsnav.navigator.client import SystemClient
from tsnav.navigator.config import NavConfig
from tsnav.ops import local

episode = find_episode("val_unseen:3")
print(episode.instruction)
with local.running([("sim", []), ("perception", []), ("planner", []), ("judge", [])], "example") as system:
    client = SystemClient(system.session, system.namespace, timeout_s=30.0)
    client.wait_for(["sim", "perception", "planner", "judge"], 10.0)

    def show(event: dict) -> None:
        if event["type"] == "plan":
            for s in event["sub_instructions"]:
                print("  sub-goal:", s["text"], s["landmarks"])
        elif event["type"] == "verdict":
            print("  judge:", event["applied"], "-", event["reasoning"])

    record, path = run_episode(client, NavConfig(), episode, sink=show)
    client.close()
print(record["status"], record["end"], {k: round(v, 3) for k, v in record["metrics"].items()})
print(f"{record['decisions']} decisions, {len(path) - 1} low-level actions, {record['calls']} reasoner calls")
