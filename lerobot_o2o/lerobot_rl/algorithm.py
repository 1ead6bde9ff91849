"""``--algorithm.type=o2o_td3``: O2O-TD3 as an algorithm of LeRobot's RL learner.

LeRobot's learner owns the loop: it adds the actor's transitions to an online replay buffer, holds the
dataset's in an offline one, and calls :meth:`O2OTD3Algorithm.update` as fast as it can. The method is the
policy's: each update is ``O2OTD3Policy.rl_loss`` at the schedule's time ``t``, the loss
``lerobot-o2o-train`` runs, so one implementation serves both trainers. What this module adds is the clock
and the batches:

- ``t`` counts updates through the offline phase (``offline_steps``, run at the learner's first training
  step on the dataset alone, before the actor's first env step), then ``offline_steps`` + the online
  transitions received (batches mixed, ``online_ratio`` of them online).
  The hand-over (f(t), g(t)) therefore runs over env steps, as in ``lerobot-o2o-train``, while the learner
  takes as many updates per env step as the two processes' speeds give.
- A batch of LeRobot's buffers becomes the policy's replay :class:`~lerobot_o2o.policies.batch.Batch`: raw
  states (the policy normalises them), the encoder's input or frozen features from pixels, which samples
  are the dataset's (the BC term, the Q filter), and which have no real successor (an episode's last
  step: LeRobot's buffers hold no final observation for it).
- The dataset's transitions are read from its Arrow table when the policy reads no camera: LeRobot's
  conversion indexes the dataset frame by frame, decoding every camera (~50 s for 500 frames here).
- Before the first update the policy's state statistics are fitted to the dataset's frames, as
  ``lerobot-o2o-train`` fits them to the demos (LeRobot's learner builds the policy from the env's features).

- HER (``her_ratio``; ``--algorithm.task`` names the reward) relabels online and demo samples alike, on
  episodes recovered from the buffers' done / truncated flags (``hindsight.py``).

Not here (yet): n-step returns, demo resets; the learner evaluates nothing (the actor's episode rewards are
its log).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from lerobot.configs import PreTrainedConfig
from lerobot.rl.algorithms.base import RLAlgorithm
from lerobot.rl.algorithms.configs import RLAlgorithmConfig, TrainingStats
from lerobot.rl.buffer import ReplayBuffer, concatenate_batch_transitions
from tqdm import tqdm

from lerobot_o2o.errors import ConfigError
from lerobot_o2o.lerobot_rl import hindsight
from lerobot_o2o.lerobot_rl.hindsight import LeRobotHindsight
from lerobot_o2o.policies.batch import Batch

ALGORITHM = "o2o_td3"


@RLAlgorithmConfig.register_subclass(ALGORITHM)
@dataclass
class O2OTD3AlgorithmConfig(RLAlgorithmConfig):
    """The method's fields are the policy's (``--policy.*``: the schedule, alpha, the demo-driven pieces);
    the learner sets ``policy_config`` from ``--policy``."""

    policy_config: PreTrainedConfig | None = None
    # The Fetch task whose reward HER recomputes for relabelled goals (needed when policy.her_ratio > 0).
    task: str | None = None

    @classmethod
    def from_policy_config(cls, policy_cfg: PreTrainedConfig) -> O2OTD3AlgorithmConfig:
        return cls(policy_config=policy_cfg)


class O2OTD3Algorithm(RLAlgorithm):
    config_class = O2OTD3AlgorithmConfig
    name = ALGORITHM

    def __init__(self, policy, config: O2OTD3AlgorithmConfig):
        from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy

        if not isinstance(policy, O2OTD3Policy):
            raise ConfigError(
                f"--algorithm.type={ALGORITHM} trains an O2O-TD3 policy, got {type(policy).__name__}: "
                "set --policy.type=o2o_td3_rl"
            )
        self.hindsight = None
        if policy.config.her_ratio:
            if config.task is None:
                raise ConfigError(
                    f"her_ratio={policy.config.her_ratio} relabels goals with the task's reward: set "
                    "--algorithm.task=reach|push|pick_and_place (or --policy.her_ratio=0)"
                )
            self.hindsight = LeRobotHindsight.for_policy(policy.config, config.task)
        if policy.config.n_step > 1:
            raise ConfigError(f"n_step={policy.config.n_step}: use 1 under lerobot.rl")
        self.policy, self.config = policy, config
        self.optimizers: dict[str, torch.optim.Optimizer] = {}
        self._optimization_step = 0
        self.env_steps = 0  # online transitions the learner holds: the schedule's online clock
        self.policy.to(policy.config.device)

    # -- the clock ---------------------------------------------------------------------------------
    @property
    def schedule_time(self) -> int:
        """``t`` of the next update: 1..offline_steps offline, then offline_steps + env steps (the last
        offline step while the actor has sent nothing: it waits for the end-of-offline weights)."""
        n = self.policy.config.offline_steps
        return min(self._optimization_step + 1, n) if not self.env_steps else n + self.env_steps

    # -- LeRobot's contract --------------------------------------------------------------------------
    def make_optimizers_and_scheduler(self) -> dict[str, torch.optim.Optimizer]:
        self.optimizers = {"policy": self.policy.make_optimizer()}
        return self.optimizers

    def get_optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return self.optimizers

    def configure_data_iterator(self, data_mixer, batch_size: int, **_: Any) -> Iterator[dict]:
        """Called at the learner's first training step: the whole offline phase runs here, on the dataset
        alone and before any env step (the actor waits for its weights), so the learner's loop and its
        checkpoints hold the online phase only; then the online batches."""
        offline, n = data_mixer.offline_buffer, self.policy.config.offline_steps
        if offline is None:  # (with none, the learner's first update would sample an empty online buffer)
            raise ConfigError(
                f"offline_steps={n} needs the demos: set --dataset.repo_id (and --dataset.root); under "
                "lerobot.rl the learner updates before the actor's first transition, so it reads them at any "
                "offline_steps"
            )
        if self._optimization_step < n:  # (a resumed run is past it)
            if self._optimization_step == 0 and self.policy.config.dataset_stats is None:
                self.fit_state_statistics(offline)
            demos = self.batches(None, offline, 0.0, batch_size)
            for _ in tqdm(range(self._optimization_step, n), desc="offline (td3_bc)", mininterval=10):
                self.update(demos)
        return self.batches(data_mixer.online_buffer, offline, data_mixer.online_ratio, batch_size)

    def batches(self, online, offline, online_ratio: float, batch_size: int) -> Iterator[dict]:
        """LeRobot batches with ``is_demo``: ``online_ratio`` from the online buffer and the rest from the
        dataset (the dataset's alone while the online buffer is empty or absent)."""
        while True:
            self.env_steps = 0 if online is None else max(self.env_steps, len(online))
            if not self.env_steps:
                parts = [(self.draw(offline, batch_size), True)]
            else:
                n_online = max(1, int(batch_size * online_ratio))
                parts = [
                    (self.draw(online, n_online), False),
                    (self.draw(offline, batch_size - n_online), True),
                ]
            # (sizes first: the concatenation extends the first batch in place; a young buffer gives fewer)
            is_demo = [torch.full((len(p["action"]),), demo, dtype=torch.bool) for p, demo in parts]
            batch = parts[0][0] if len(parts) == 1 else concatenate_batch_transitions(*(p for p, _ in parts))
            batch["is_demo"] = torch.cat(is_demo)
            yield batch

    def draw(self, buffer: ReplayBuffer, n: int) -> dict:
        """``n`` transitions of ``buffer`` (fewer while it holds fewer), ``her_ratio`` of them relabelled."""
        if self.hindsight is None:
            return buffer.sample(n)
        batch, idx = hindsight.sample(buffer, n)
        return self.hindsight.relabel(buffer, batch, idx)

    def update(self, batch_iterator: Iterator[dict]) -> TrainingStats:
        """One update: a batch, ``rl_loss`` at ``t``, the optimizer step, the targets (``policy.update``)."""
        raw = next(batch_iterator)
        t = self.schedule_time
        loss, info = self.policy.rl_loss(self.replay_batch(raw), t)
        if not math.isfinite(loss.item()):
            raise FloatingPointError(f"non-finite loss at update {self._optimization_step} ({info})")
        optimizer = self.optimizers["policy"]
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        params = [p for group in optimizer.param_groups for p in group["params"]]
        grad_norm = torch.nn.utils.clip_grad_norm_(params, self.policy.config.grad_clip_norm).item()
        optimizer.step()
        self.policy.update()
        self._optimization_step += 1
        values = {k: float(v) for k, v in info.items() if isinstance(v, int | float)}
        losses = {k: values.pop(k) for k in ("critic_loss", "actor_loss", "bc_mse") if k in values}
        extra = values | {"schedule_t": float(t), "env_steps": float(self.env_steps)}
        return TrainingStats(losses=losses, grad_norms={"policy": grad_norm}, extra=extra)

    def get_weights(self) -> dict[str, Any]:
        """The whole policy for the actor: its actor, the critics (IBRL's choice between actors acts through
        them), the offline actor, the state statistics, the update count (the actor's hand-over cue)."""
        policy = {k: v.detach().cpu() for k, v in self.policy.state_dict().items()}
        return {"policy": policy, "env_steps": torch.tensor(self.env_steps)}  # (a resumed actor's clock)

    def load_weights(self, weights: dict[str, Any], device: str | torch.device = "cpu") -> None:
        self.policy.load_state_dict({k: v.to(device) for k, v in weights["policy"].items()})

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Every tensor is the policy's (targets, critics, the offline actor, the update count); they are
        kept here too because LeRobot's learner restores a resumed run's policy from this file alone (it
        rebuilds the policy from its config)."""
        return {f"policy.{k}": v for k, v in self.policy.state_dict().items()}

    def load_state_dict(
        self, state_dict: dict[str, torch.Tensor], device: str | torch.device = "cpu"
    ) -> None:
        policy = {k.removeprefix("policy."): v.to(device) for k, v in state_dict.items()}
        self.policy.load_state_dict(policy)

    # -- from LeRobot's buffers to the policy's batch ----------------------------------------------
    def replay_batch(self, raw: dict) -> Batch:
        policy = self.policy
        state, next_state = raw["state"], raw["next_state"]
        obs, next_obs = policy.raw_states(state), policy.raw_states(next_state)
        frames = next_frames = None
        if policy.stores_encoder_input:  # fine-tuning: the frames' input to the layers that learn
            frames, next_frames = policy.replay_frames(state), policy.replay_frames(next_state)
        elif policy.encoder is not None:  # frozen: a random crop's features, as stored by lerobot-o2o-train
            with torch.no_grad():
                keys = policy.config.camera_keys
                obs = torch.cat([policy.encoder({k: state[k] for k in keys}, random_crop=True), obs], -1)
                nxt = policy.encoder({k: next_state[k] for k in keys}, random_crop=True)
                next_obs = torch.cat([nxt, next_obs], -1)
        done, truncated, is_demo = raw["done"].bool(), raw["truncated"].bool(), raw["is_demo"].to(obs.device)
        return Batch(
            obs=obs,
            action=raw["action"],
            reward=raw["reward"].float(),
            next_obs=next_obs,
            terminal=(done & ~truncated & ~is_demo).float(),  # (an env's termination, never Fetch's)
            is_demo=is_demo,
            obs_frames=frames,
            next_frames=next_frames,
            # An episode's last step has no successor in LeRobot's buffers: the dataset's conversion marks it
            # done with the frame itself as next state, the online buffer (optimize_memory) holds the next
            # episode's first frame after a time limit. Masked, as lerobot-o2o-train masks a demo's last frame.
            valid=~(truncated | (done & is_demo)),
        )

    @torch.no_grad()
    def fit_state_statistics(self, offline: ReplayBuffer) -> None:
        keys = self.policy.config.state_keys
        if keys:
            raw = self.policy.raw_states({k: offline.states[k][: len(offline)] for k in keys})
            self.policy.state_input.fit(raw.to(self.policy.state_input.mean.device))


def transitions_from_columns(dataset, state_keys: list[str]) -> list[dict]:
    """LeRobot's ``ReplayBuffer._lerobotdataset_to_transitions`` for camera-free ``state_keys``, from the
    Arrow table (the same transitions: an episode's last frame is done, truncated and its own next state)."""
    from lerobot_o2o.data.load import numeric_columns

    columns = numeric_columns(dataset, ["episode_index", "action", "next.reward", "next.done", *state_keys])
    episode = np.asarray(columns["episode_index"]).reshape(-1)
    last = np.r_[episode[1:] != episode[:-1], True]
    done = np.asarray(columns["next.done"]).reshape(-1).astype(bool) if "next.done" in columns else last
    states = {k: torch.as_tensor(np.asarray(columns[k], dtype=np.float32)) for k in state_keys}
    actions = torch.as_tensor(np.asarray(columns["action"], dtype=np.float32))
    rewards = np.asarray(columns["next.reward"], dtype=np.float64).reshape(-1)
    transitions = []
    for i in range(len(episode)):
        following = i if done[i] or last[i] else i + 1
        transitions.append(
            {
                "state": {k: v[i : i + 1] for k, v in states.items()},
                "action": actions[i : i + 1],
                "reward": float(rewards[i]),
                "next_state": {k: v[following : following + 1] for k, v in states.items()},
                "done": bool(done[i]),
                "truncated": bool(done[i]),
                "complementary_info": None,
            }
        )
    return transitions


def install() -> None:
    """Shims for 0.6.1's ``lerobot.rl``, each to drop once upstream has its fix: ``get_algorithm_class``
    names SAC alone (wrapped to answer ``o2o_td3``; every algorithm's pushed weights then carry the learner's
    update count, :func:`count_updates_in_weights`); an empty online buffer cannot be checkpointed; a
    state dataset's transitions are read from its table, not decoded frame by frame."""
    from lerobot.rl.algorithms import factory

    if getattr(factory.get_algorithm_class, "o2o_wrapped", False):
        return
    upstream = factory.get_algorithm_class

    def get_algorithm_class(name: str):
        cls = O2OTD3Algorithm if name == ALGORITHM else upstream(name)
        count_updates_in_weights(cls)
        return cls

    get_algorithm_class.o2o_wrapped = True
    factory.get_algorithm_class = get_algorithm_class

    # A checkpoint due before the actor's first transition arrives (the learner saves every save_freq
    # updates, and the offline phase holds none) would stop the learner: 0.6.1 cannot write an empty buffer.
    upstream_save = ReplayBuffer.to_lerobot_dataset

    def to_lerobot_dataset(self, *args, **kwargs):
        if not len(self):
            logging.getLogger(__name__).info("no online transition yet: the checkpoint holds no replay")
            return None
        return upstream_save(self, *args, **kwargs)

    ReplayBuffer.to_lerobot_dataset = to_lerobot_dataset

    upstream_convert = ReplayBuffer._lerobotdataset_to_transitions

    def lerobotdataset_to_transitions(dataset, state_keys=None):
        keys, columns = list(state_keys or []), dataset.hf_dataset.column_names
        camera_free = keys and all(k in columns for k in keys)  # (videos are no column of the table)
        if camera_free and not any(c.startswith("complementary_info.") for c in columns):
            return transitions_from_columns(dataset, keys)
        return upstream_convert(dataset, state_keys)

    lerobotdataset_to_transitions.upstream = upstream_convert
    ReplayBuffer._lerobotdataset_to_transitions = staticmethod(lerobotdataset_to_transitions)


UPDATES = "optimization_step"  # the key of the learner's update count in the weights it pushes


def count_updates_in_weights(cls: type[RLAlgorithm]) -> None:
    """Add the learner's update count to the weights ``cls`` pushes to the actor, so that the actor can keep
    within ``max_steps_ahead`` env steps of any algorithm's learner (0.6.1's SAC sends its actor's weights
    alone). ``load_weights`` of each algorithm reads only its own keys."""
    if getattr(cls.get_weights, "counts_updates", False):
        return
    upstream = cls.get_weights

    def get_weights(self) -> dict[str, Any]:
        return {**upstream(self), UPDATES: torch.tensor(int(self.optimization_step))}

    get_weights.counts_updates = True
    cls.get_weights = get_weights
