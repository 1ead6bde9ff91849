"""What training did between two evaluation rows: the means of the update metrics (critic loss, mean Q,
lambda, BC error, ...) and the behaviour policy's episode success. An eval row alone says *that* success fell
at the hand-over; these columns say what the critic and the explorer were doing meanwhile."""

from __future__ import annotations

from collections import defaultdict

# The schedule's values are already columns of their own; everything else a policy's loss reports is averaged.
NOT_AVERAGED = frozenset({"bc_weight"})


class TrainStats:
    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.sums: dict[str, float] = defaultdict(float)
        self.counts: dict[str, int] = defaultdict(int)
        self.episodes: list[bool] = []
        self.demo_start_episodes: list[bool] = []  # episodes started from a demo state (demo_reset_ratio)
        self.behaviour: dict[str, list[float]] = defaultdict(lambda: [0.0, 0])  # key -> [sum, count]

    def add_update(self, info: dict[str, float]) -> None:
        """One update's metrics (keys a policy reports only on some updates, e.g. lambda, count those)."""
        for key, value in info.items():
            if key not in NOT_AVERAGED:
                self.sums[key] += float(value)
                self.counts[key] += 1

    def add_behaviour(self, info: dict[str, float]) -> None:
        """One env step's report of how the behaviour policy chose (``policy.explore_info``)."""
        for key, value in info.items():
            self.behaviour[key][0] += float(value)
            self.behaviour[key][1] += 1

    def add_episode(self, success: bool, from_demo: bool = False) -> None:
        """A finished online episode of the behaviour policy (exploration noise included); one that started
        from a demo state (``from_demo``) is counted apart: its success says less about the policy."""
        (self.demo_start_episodes if from_demo else self.episodes).append(bool(success))

    def row(self) -> dict[str, float | int]:
        """``train_<metric>`` means, ``explore_<metric>`` means of the behaviour reports, ``explore_episodes``
        and ``explore_success`` (episodes finished since the last row; the success key only when there
        were some), then starts the next window."""
        row: dict[str, float | int] = {f"train_{k}": self.sums[k] / self.counts[k] for k in self.sums}
        row |= {f"explore_{k}": total / count for k, (total, count) in self.behaviour.items()}
        row["explore_episodes"] = len(self.episodes)
        if self.episodes:
            row["explore_success"] = sum(self.episodes) / len(self.episodes)
        if self.demo_start_episodes:  # (only runs with demo resets have these columns)
            row["explore_demo_start_episodes"] = len(self.demo_start_episodes)
            row["explore_demo_start_success"] = sum(self.demo_start_episodes) / len(self.demo_start_episodes)
        self.reset()
        return row

    def state_dict(self) -> dict[str, object]:
        """The window so far (checkpointed, so a resumed run's next row covers the whole window)."""
        return {
            "sums": dict(self.sums),
            "counts": dict(self.counts),
            "episodes": list(self.episodes),
            "demo_start_episodes": list(self.demo_start_episodes),
            "behaviour": {k: list(v) for k, v in self.behaviour.items()},
        }

    def load_state_dict(self, state: dict[str, object]) -> None:
        self.reset()
        self.sums.update(state["sums"])
        self.counts.update(state["counts"])
        self.episodes.extend(state["episodes"])
        self.demo_start_episodes.extend(state.get("demo_start_episodes", []))  # older: none
        self.behaviour.update({k: list(v) for k, v in state.get("behaviour", {}).items()})  # older: none
