"""The replay buffer shared by every policy: frames of features, and transitions between frames.

An observation is stored once, as a *frame*: ``K`` feature vectors (the frozen encoder's output for ``K``
random crops of the images, drawn when the frame is inserted — or ``K = 1`` for state observations) plus the
raw low-dimensional state. A transition refers to two frames (observation, next observation), so
each env step adds one frame, not two. Sampling picks a crop independently for the observation and the
next observation, which is DrQ/CURL's random-crop augmentation without running the CNN on every update.

Memory per frame with the three-camera default: 4 crops x 256 x float16 = 2 KB (vs ~254 KB for LeRobot's
float32 image buffer), so a 200k-step run fits in ~0.5 GB.

States are stored *raw* (metres, as the env gives them): the policy normalises them when it reads a batch
(``FeaturePolicy.replay_observations``), with the function it acts with. Transitions that continue one
another (a transition's observation is the previous one's next observation) form an episode, which is
what hindsight relabelling (:class:`Hindsight`, HER's "future" strategy) draws its goals from.

When the policy fine-tunes its encoder, features change with every update and cannot be stored. A frame
then also holds the encoder's *input* (``frame_shape``: the frozen convs' maps over the whole image, float16,
or the uint8 views), one per frame, cropped and encoded by the policy at sampling time
(``FeaturePolicy.replay_observations``); ``Batch.obs``/``next_obs`` are then the states alone. What a frozen
network makes of those inputs (the end-of-offline encoder the anchor reads) is computed once per frame and
kept beside them (:meth:`ReplayBuffer.cache_frames`), not at every update.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from lerobot_o2o.policies.batch import Batch


@dataclass(frozen=True)
class Hindsight:
    """HER's "future" relabelling (``O2OTD3Config.her_ratio``): ``ratio`` of a batch gets as its goal the
    achieved goal after a uniformly drawn later (or the same) transition of its episode, in both its
    observation and next observation, and the reward ``reward(achieved_next, goal)``."""

    ratio: float
    achieved: list[int]  # columns of the raw state that hold the achieved goal (block or gripper xyz)
    desired: list[int]  # columns of the raw state that hold the goal
    reward: Callable[[np.ndarray, np.ndarray], np.ndarray]  # the env's compute_reward(achieved, goal)


class ReplayBuffer:
    def __init__(
        self,
        capacity: int,
        num_crops: int,
        feature_dim: int,
        state_dim: int,
        action_dim: int,
        frame_shape: tuple[int, ...] | None = None,
        frame_dtype: np.dtype | type = np.float16,
    ):
        self.capacity = capacity  # transitions (frames get capacity + room for episode starts)
        frame_capacity = capacity * 2 + 16  # worst case: one-step episodes (np.zeros: pages stay unused)
        self.features = np.zeros((frame_capacity, num_crops, feature_dim), dtype=np.float16)
        # the encoder inputs when the policy fine-tunes its encoder (module docstring)
        self.frames = None if frame_shape is None else np.zeros((frame_capacity, *frame_shape), frame_dtype)
        self.cached: np.ndarray | None = None  # (frame_capacity, F) per frame: cache_frames' outputs
        self.num_cached = 0  # frames [0, num_cached) have theirs
        self.states = np.zeros((frame_capacity, state_dim), dtype=np.float32)
        self.obs_idx = np.zeros(capacity, dtype=np.int64)
        self.next_idx = np.zeros(capacity, dtype=np.int64)
        self.actions = np.zeros((capacity, action_dim), dtype=np.float32)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.terminals = np.zeros(capacity, dtype=np.float32)
        self.is_demo = np.zeros(capacity, dtype=bool)
        self.episode = np.zeros(capacity, dtype=np.int64)  # per transition: its episode's id
        self.episode_last = np.zeros(capacity, dtype=np.int64)  # per episode id: its newest transition
        self.num_frames = 0
        self.size = 0

    @property
    def num_crops(self) -> int:
        return self.features.shape[1]

    def add_frame(self, features: np.ndarray, state: np.ndarray, frame: np.ndarray | None = None) -> int:
        """Store one observation: ``features`` (K, feature_dim) (feature_dim may be 0), ``state`` (state_dim,),
        and ``frame`` (frame_shape) when the buffer keeps encoder inputs."""
        if self.num_frames >= len(self.states):
            raise RuntimeError(f"replay buffer full ({len(self.states)} frames): raise its capacity")
        if (frame is None) != (self.frames is None):
            raise ValueError("pass a frame exactly when the buffer was built with a frame_shape")
        i = self.num_frames
        self.features[i] = features
        self.states[i] = state
        if self.frames is not None:
            self.frames[i] = frame
        self.num_frames += 1
        return i

    def add_frames(
        self, features: np.ndarray, states: np.ndarray, frames: np.ndarray | None = None
    ) -> list[int]:
        """:meth:`add_frame` for N observations at once (``frames`` None when the buffer keeps no encoder
        inputs); returns their ids."""
        stored = [None] * len(states) if frames is None else frames
        return [self.add_frame(f, s, x) for f, s, x in zip(features, states, stored, strict=True)]

    def add_transition(
        self, obs: int, action: np.ndarray, reward: float, next_obs: int, terminal: bool, demo: bool = False
    ) -> None:
        if self.size >= self.capacity:
            raise RuntimeError(f"replay buffer full ({self.capacity} transitions): raise its capacity")
        i = self.size
        self.obs_idx[i], self.next_idx[i] = obs, next_obs
        self.actions[i], self.rewards[i], self.terminals[i], self.is_demo[i] = action, reward, terminal, demo
        continues = i > 0 and self.next_idx[i - 1] == obs and not self.terminals[i - 1]
        self.episode[i] = self.episode[i - 1] if continues else (self.episode[i - 1] + 1 if i else 0)
        self.episode_last[self.episode[i]] = i
        self.size += 1

    def cache_frames(self, encode: Callable[[torch.Tensor], torch.Tensor] | None, chunk: int = 256) -> None:
        """Keep ``encode``'s output for every stored encoder input not yet through it (no-op for None).
        ``encode`` must be a fixed function (a frozen network): the first call's outputs stand for every later
        one. Each frame goes through once, in the chunks its arrival gives (a checkpoint keeps the outputs,
        so a resumed run reads the bits the uninterrupted one read); :meth:`sample` returns them as
        ``Batch.obs_cached`` / ``next_cached``."""
        if encode is None or self.frames is None:
            return
        while self.num_cached < self.num_frames:
            start = self.num_cached
            end = min(start + chunk, self.num_frames)
            with torch.no_grad():
                out = encode(torch.as_tensor(self.frames[start:end])).float().cpu().numpy()
            if self.cached is None:  # (np.zeros: pages stay unused until written)
                self.cached = np.zeros((len(self.frames), out.shape[-1]), dtype=np.float32)
            self.cached[start:end] = out
            self.num_cached = end

    @property
    def num_demos(self) -> int:
        """Demos are inserted first, so they are transitions ``[0, num_demos)``."""
        return int(self.is_demo[: self.size].sum())

    def sample(
        self,
        batch_size: int,
        rng: np.random.Generator,
        device: str | torch.device = "cpu",
        demo_ratio: float | None = None,
        n_step: int = 1,
        gamma: float = 0.99,
        hindsight: Hindsight | None = None,
        keep_recorded_goals: bool = False,
    ) -> Batch:
        """``demo_ratio=None``: uniform over all transitions (demos included: the buffer starts with them).
        Otherwise that fraction of the batch is drawn from the demos and the rest from online data.

        ``n_step > 1``: each sample sums up to ``n_step`` discounted rewards along its episode (stopping at a
        terminal, the episode's end or the newest transition) and bootstraps from the frame reached.
        ``hindsight``: relabel a share of the batch with goals achieved later in its episode (HER);
        ``keep_recorded_goals``: also return the observations as recorded (``Batch.recorded_obs``)."""
        demos = self.num_demos
        if demo_ratio is None or demos in (0, self.size):
            idx = rng.integers(0, self.size, batch_size)
        else:
            n_demo = round(demo_ratio * batch_size)
            idx = np.concatenate(
                [rng.integers(0, demos, n_demo), rng.integers(demos, self.size, batch_size - n_demo)]
            )
        k_obs = rng.integers(0, self.num_crops, batch_size)
        k_next = rng.integers(0, self.num_crops, batch_size)
        reward, last, discount = self._n_step(idx, n_step, gamma)
        obs_frames, next_frames = self.obs_idx[idx], self.next_idx[last]
        states, next_states = self.states[obs_frames], self.states[next_frames]
        recorded = None
        if hindsight is not None and hindsight.ratio > 0:
            if keep_recorded_goals:
                recorded = self._features(obs_frames, k_obs, states, device)  # before the goals change
            reward = self._relabel(idx, states, next_states, reward, hindsight, rng)
        return Batch(
            obs=self._features(obs_frames, k_obs, states, device),
            action=torch.as_tensor(self.actions[idx], device=device),
            reward=torch.as_tensor(reward, device=device),
            next_obs=self._features(next_frames, k_next, next_states, device),
            terminal=torch.as_tensor(self.terminals[last], device=device),
            is_demo=torch.as_tensor(self.is_demo[idx], device=device),
            discount=None if n_step == 1 else torch.as_tensor(discount, device=device),
            obs_frames=self._frames(obs_frames, device),
            next_frames=self._frames(next_frames, device),
            recorded_obs=recorded,
            obs_cached=self._cached(obs_frames, device),
            next_cached=self._cached(next_frames, device),
        )

    def _n_step(self, idx: np.ndarray, n: int, gamma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Summed discounted rewards, the index of the last transition used, and gamma^steps."""
        reward = self.rewards[idx].copy()
        last = idx.copy()
        discount = np.full(len(idx), gamma, dtype=np.float32)
        alive = self.terminals[idx] == 0
        for _ in range(n - 1):
            nxt = np.minimum(last + 1, self.size - 1)
            # the episode goes on iff the next stored transition starts where this one ended
            alive &= (last + 1 < self.size) & (self.obs_idx[nxt] == self.next_idx[last])
            last = np.where(alive, nxt, last)
            reward += np.where(alive, discount * self.rewards[nxt], 0.0).astype(np.float32)
            discount = np.where(alive, discount * gamma, discount).astype(np.float32)
            alive &= self.terminals[last] == 0
        return reward, last, discount

    def _relabel(
        self,
        idx: np.ndarray,
        states: np.ndarray,
        next_states: np.ndarray,
        reward: np.ndarray,
        her: Hindsight,
        rng: np.random.Generator,
    ) -> np.ndarray:
        """HER "future": in place on ``states``/``next_states`` (copies), returns the rewards."""
        chosen = np.flatnonzero(rng.random(len(idx)) < her.ratio)
        if len(chosen) == 0:
            return reward
        i = idx[chosen]
        last = self.episode_last[self.episode[i]]
        future = i + (rng.random(len(i)) * (last - i + 1)).astype(np.int64)
        goal = self.states[self.next_idx[future]][:, her.achieved]
        states[np.ix_(chosen, her.desired)] = goal
        next_states[np.ix_(chosen, her.desired)] = goal
        reward = reward.copy()
        reward[chosen] = her.reward(next_states[np.ix_(chosen, her.achieved)], goal)
        return reward

    def _features(self, frames: np.ndarray, crops: np.ndarray, states: np.ndarray, device) -> torch.Tensor:
        encoded = self.features[frames, crops].astype(np.float32)
        return torch.as_tensor(np.concatenate([encoded, states], axis=1), device=device)

    def _frames(self, frames: np.ndarray, device) -> torch.Tensor | None:
        return None if self.frames is None else torch.as_tensor(self.frames[frames], device=device)

    def _cached(self, frames: np.ndarray, device) -> torch.Tensor | None:
        """The kept outputs of ``frames``, or None unless every one of them has its own."""
        if self.cached is None or frames.max(initial=-1) >= self.num_cached:
            return None
        return torch.as_tensor(self.cached[frames], device=device)

    # -- checkpointing -------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, np.ndarray]:
        f, n = self.num_frames, self.size
        return {
            "features": self.features[:f],
            "states": self.states[:f],
            "obs_idx": self.obs_idx[:n],
            "next_idx": self.next_idx[:n],
            "actions": self.actions[:n],
            "rewards": self.rewards[:n],
            "terminals": self.terminals[:n],
            "is_demo": self.is_demo[:n],
            **({} if self.frames is None else {"frames": self.frames[:f]}),
            **({} if self.cached is None else {"cached": self.cached[: self.num_cached]}),
        }

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        f, n = len(state["states"]), len(state["obs_idx"])
        if (
            state["features"].shape[1:] != self.features.shape[1:]
            or state["states"].shape[1:] != self.states.shape[1:]
        ):
            raise ValueError(
                f"checkpointed buffer holds frames {state['features'].shape[1:]} + state {state['states'].shape[1:]}, "
                f"this run expects {self.features.shape[1:]} + {self.states.shape[1:]}: the config changed"
            )
        mine = None if self.frames is None else self.frames.shape[1:]
        theirs = state["frames"].shape[1:] if "frames" in state else None
        if mine != theirs:
            raise ValueError(
                f"checkpointed buffer holds encoder inputs {theirs}, this run expects {mine}: the config "
                "changed (finetune_encoder / frozen_conv_layers)"
            )
        self.features[:f], self.states[:f] = state["features"], state["states"]
        if self.frames is not None:
            self.frames[:f] = state["frames"]
        self.cached, self.num_cached = None, 0  # (a checkpoint from before the cache: the next call fills it)
        if "cached" in state:
            self.cached = np.zeros((len(self.frames), state["cached"].shape[-1]), dtype=np.float32)
            self.num_cached = len(state["cached"])
            self.cached[: self.num_cached] = state["cached"]
        for name in ("obs_idx", "next_idx", "actions", "rewards", "terminals", "is_demo"):
            getattr(self, name)[:n] = state[name]
        self.num_frames, self.size = f, n
        # the episodes follow from the transitions (as add_transition derives them)
        starts = np.ones(n, dtype=bool)
        starts[1:] = (self.next_idx[: n - 1] != self.obs_idx[1:n]) | (self.terminals[: n - 1] != 0)
        self.episode[:n] = np.cumsum(starts) - 1
        self.episode_last[:] = 0
        np.maximum.at(self.episode_last, self.episode[:n], np.arange(n))
