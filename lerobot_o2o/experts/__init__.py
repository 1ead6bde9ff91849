"""Scripted state-based experts for the Fetch tasks, and their degraded "non-expert" variant.

``make_expert("push")`` gives the expert, ``make_expert("push", "non_expert", seed=3)`` the degraded one.
"""

from __future__ import annotations

from lerobot_o2o.experts.base import Expert
from lerobot_o2o.experts.non_expert import NonExpert
from lerobot_o2o.experts.pick_and_place import PickAndPlaceExpert
from lerobot_o2o.experts.push import PushExpert
from lerobot_o2o.experts.reach import ReachExpert

TASKS = ("reach", "push", "pick_and_place")
MODES = ("expert", "non_expert")

_EXPERTS: dict[str, type[Expert]] = {
    "reach": ReachExpert,
    "push": PushExpert,
    "pick_and_place": PickAndPlaceExpert,
}

# Per-step probability of a uniform random action that brings each expert to ~20% final-step success
# (calibrated on env seeds 0..199 x 10 noise seeds: reach 0.199, push 0.191, pick_and_place 0.201; checked on
# held-out seeds 10000.. by benchmarks/expert_success.py). Success falls by ~1-3 points per 0.01 of p.
NON_EXPERT_RANDOM_ACTION_PROB: dict[str, float] = {
    "reach": 0.89,  # Reach is easy: the expert recovers from almost anything, so most steps must be random
    "push": 0.62,
    "pick_and_place": 0.33,  # a random action while carrying often opens the fingers and drops the block
}


def make_expert(task: str, mode: str = "expert", seed: int = 0) -> Expert:
    """The scripted controller for ``task``; ``seed`` only drives the non-expert's random actions."""
    if task not in _EXPERTS:
        raise ValueError(f"unknown task {task!r}; valid tasks: {', '.join(TASKS)}")
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; valid modes: {', '.join(MODES)}")
    expert = _EXPERTS[task]()
    if mode == "non_expert":
        return NonExpert(expert, NON_EXPERT_RANDOM_ACTION_PROB[task], seed=seed)
    return expert


__all__ = [
    "MODES",
    "NON_EXPERT_RANDOM_ACTION_PROB",
    "TASKS",
    "Expert",
    "NonExpert",
    "PickAndPlaceExpert",
    "PushExpert",
    "ReachExpert",
    "make_expert",
]
