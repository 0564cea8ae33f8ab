"""Navigator settings, the `[nav]` section: stages, budgets and thresholds of the three-step loop."""

from __future__ import annotations

from dataclasses import dataclass

from tsnav.kernel.fields import setting

STAGES = ("forward", "now", "backward")


@dataclass(frozen=True)
class NavConfig:
    stages: str = setting(
        "stages run: now (one sub-goal, no audit), forward,now (no audit) or forward,now,backward",
        "forward,now,backward",
    )
    max_steps: int = setting(
        "look-now decisions per episode (at least; see steps_per_sub_goal); when spent it ends without STOP",
        40,
    )
    steps_per_sub_goal: int = setting(
        "a plan of n sub-goals gets max(max_steps, n x this) decisions: long instructions, and the audit's"
        " recoveries on them, need more",
        6,
    )
    max_subgoal_steps: int = setting(
        "decisions on one sub-goal before it is taken as tentatively reached and audited", 8
    )
    distance_threshold_m: float = setting(
        "a sub-goal of a plan is ready (for the audit) when look now puts its landmark closer than this", 1.5
    )
    max_subgoal_decisions: int = setting(
        "decisions on one sub-goal, those after its stays, backtracks and look-arounds included, after which"
        " the audit lets it go: any verdict but continue becomes continue",
        24,
    )
    max_stays: int = setting("stay verdicts per sub-goal; the next one escalates to look-around", 2)
    max_backtracks: int = setting("backtracks per episode; beyond, a backtrack verdict escalates", 3)
    max_look_arounds: int = setting("look-arounds per episode; beyond, a look-around verdict continues", 3)
    look_around_candidates: int = setting(
        "candidates a look-around visits (nearest the agent's heading first; the way back last)", 2
    )
    look_around_confidence: int = setting(
        "a continue verdict with a confidence below this becomes a look-around (while any are left; once"
        " per sub-goal)",
        3,
    )
    look_around_steps: int = setting(
        "decisions after a look-around before the sub-goal's next audit: enough to take the way it showed,"
        " not a second search",
        3,
    )
    send_views: bool = setting(
        "send candidate view images to the planner (set with llm.images for multimodal models)", False
    )
    describer: str = setting("candidate describer asked of perception; empty: the service's default", "")
    perception_fetches: bool = setting(
        "perception fetches each panorama from the sim itself, so none crosses the navigator's link "
        "(about 8 MB a decision less); false: the navigator carries it, for a perception that cannot "
        "reach the sim. A perception that cannot fetch gets it carried anyway",
        True,
    )

    def stage_set(self) -> frozenset[str]:
        """The stages as a set; ValueError for an unknown stage or a combination the method lacks."""
        parts = frozenset(p.strip() for p in self.stages.split(",") if p.strip())
        unknown = parts - set(STAGES)
        if unknown:
            raise ValueError(f"unknown stage(s) {', '.join(sorted(unknown))} (forward, now, backward)")
        if "now" not in parts:
            raise ValueError("the stages must include now (look now moves the agent)")
        if "backward" in parts and "forward" not in parts:
            raise ValueError("backward audits sub-goals, so it needs forward: use forward,now,backward")
        return parts
