"""HER for a goal seen only through the cameras (``--rendered_hindsight=true``, the paper's GSI setting).

HER relabels a goal vector; a policy that sees the goal only in its views (the marker and disc drawn in
them, the goal camera aimed at it) has none to relabel. Here each online episode is stored a second time
as if its goal had been where the block ended (HER's "final" strategy): the env restores every step's
simulator state with the goal moved there and renders the views again (``O2OFetchEnv.with_goal``), and
the copy's rewards are recomputed toward that goal. One extra render of every view per env step, at each
episode's end; the copy's transitions are ordinary online samples (not demos, not counted as episodes).
"""

from __future__ import annotations

from typing import Any

import numpy as np


class EpisodeTrace:
    """The online episode in progress as the env's snapshots, the actions and the terminal flags; at its
    end :meth:`store` adds its copy toward the final goal to the buffer. Disabled, every call does nothing
    (the run is the one without it, number for number)."""

    def __init__(self, enabled: bool):
        self.enabled = enabled
        self.snapshots: list[dict[str, np.ndarray]] = []
        self.actions: list[np.ndarray] = []
        self.terminals: list[bool] = []

    def start(self, collector) -> None:
        """A new episode, at its first observation."""
        if self.enabled:
            self.snapshots, self.actions, self.terminals = [collector.call("snapshot")], [], []

    def step(self, collector, action: np.ndarray, terminated: bool) -> None:
        if self.enabled:
            self.snapshots.append(collector.call("snapshot"))
            self.actions.append(np.asarray(action, dtype=np.float32))
            self.terminals.append(bool(terminated))

    def store(self, collector, insert_frame, buffer) -> None:
        """The episode toward the block's final position: its re-rendered frames (``insert_frame``: the
        trainer's, an observation in, a frame id out) and its transitions with the recomputed rewards."""
        if not self.enabled or not self.actions:
            return
        observations, rewards = collector.call("with_goal", self.snapshots)
        frames = [insert_frame(obs)[0] for obs in observations]
        for i, action in enumerate(self.actions):
            buffer.add_transition(frames[i], action, float(rewards[i]), frames[i + 1], self.terminals[i])

    # the part of a mid-episode checkpoint (lifecycle.py): a resumed run stores the same copy
    def state_dict(self) -> dict[str, Any] | None:
        if not self.enabled:
            return None
        return {"snapshots": self.snapshots, "actions": self.actions, "terminals": self.terminals}

    def load_state_dict(self, state: dict[str, Any] | None) -> None:
        if self.enabled and state is not None:
            self.snapshots, self.actions, self.terminals = (
                state["snapshots"],
                state["actions"],
                state["terminals"],
            )
