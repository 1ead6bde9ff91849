"""The networks both policies build: the state input (raw states -> what the networks read), MLPs, the
batched critic ensemble, and their soft update and optimizer."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from lerobot_o2o.envs.state import BLOCK_COLUMNS, GOAL_COLUMNS, GRIPPER_COLUMNS
from lerobot_o2o.errors import ConfigError
from lerobot_o2o.policies.feature_config import FeaturePolicyConfig


class StateInput(nn.Module):
    """Raw low-dimensional inputs -> the normalised, clipped vector the networks read (the one function for
    acting and for training from the replay buffer).

    The raw vector is the policy's ``state_keys`` side by side (what the buffer stores). With
    ``relative_positions`` it gains block - gripper (block tasks) and goal - achieved goal, in metres. Each
    entry is then standardised with a mean and a floored std and clipped to ``state_clip``. The statistics
    are buffers, saved in the policy's weights and restored by ``from_pretrained``. ``lerobot-o2o-train``
    fits them to the demo frames (:meth:`fit`); built from a dataset's per-feature statistics alone (as
    ``lerobot-train`` builds a policy), a relative position gets mean_a - mean_b and sqrt(var_a + var_b),
    a cruder scale: the block is within 2 cm of the gripper through most of a PickAndPlace demo, while
    both move over ~10 cm.
    """

    def __init__(self, config: FeaturePolicyConfig, dataset_stats: dict[str, dict[str, Any]] | None = None):
        super().__init__()
        self.clip = config.state_clip
        widths = [config.input_features[k].shape[0] for k in config.state_keys]
        self.offsets = dict(zip(config.state_keys, np.cumsum([0, *widths])[:-1].tolist(), strict=True))
        self.raw_dim = int(sum(widths))
        self.actor_raw_dim = int(sum(config.input_features[k].shape[0] for k in config.actor_state_keys))
        # (a, b) column pairs: a relative position is raw[a] - raw[b]
        # The raw columns the networks read: all, or with goal_vector environment_state's goal alone (the
        # buffer stores the rest, the block, for hindsight's achieved goal)
        self.kept = list(range(self.raw_dim))
        if config.goal_vector:
            key = "observation.environment_state"
            hidden = set(self.columns(key, slice(0, config.input_features[key].shape[0])))
            hidden -= set(self.columns(key, GOAL_COLUMNS))
            self.kept = [c for c in self.kept if c not in hidden]
        self.pairs: list[tuple[list[int], list[int]]] = []
        if config.relative_positions:
            gripper = self.columns("observation.state", GRIPPER_COLUMNS)
            achieved = gripper
            if config.achieved_goal == "block" and not config.goal_vector:  # (goal_vector: no block in)
                achieved = self.columns("observation.environment_state", BLOCK_COLUMNS)
                self.pairs.append((achieved, gripper))
            self.pairs.append((self.columns("observation.environment_state", GOAL_COLUMNS), achieved))
        self.dim = len(self.kept) + 3 * len(self.pairs)
        mean, std = torch.zeros(self.dim), torch.ones(self.dim)
        if dataset_stats is not None:
            raw_mean = torch.cat([_stat(dataset_stats, k, "mean") for k in config.state_keys])
            raw_std = torch.cat([_stat(dataset_stats, k, "std") for k in config.state_keys])
            rel_mean = [raw_mean[a] - raw_mean[b] for a, b in self.pairs]
            rel_std = [(raw_std[a] ** 2 + raw_std[b] ** 2).sqrt() for a, b in self.pairs]
            mean = torch.cat([raw_mean[self.kept], *rel_mean])
            std = torch.cat([raw_std[self.kept], *rel_std]).clamp(min=config.state_std_floor or 1e-8)
        self.register_buffer("mean", mean)
        self.register_buffer("std", std)
        self.std_floor = config.state_std_floor or 1e-8

    @torch.no_grad()
    def fit(self, raw: Tensor) -> None:
        """Set the statistics from raw frames ``(N, raw_dim)`` (the demos), derived entries included."""
        derived = self.derived(raw)
        self.mean.copy_(derived.mean(0))
        self.std.copy_(derived.std(0, correction=0).clamp(min=self.std_floor))

    def columns(self, key: str, columns: slice) -> list[int]:
        """Indices in the raw vector of ``columns`` of input ``key``."""
        if key not in self.offsets:
            raise ValueError(f"{key} is not among the policy's state inputs {list(self.offsets)}")
        return list(range(self.offsets[key] + columns.start, self.offsets[key] + columns.stop))

    def derived(self, raw: Tensor) -> Tensor:
        """``(..., raw_dim)`` -> the kept columns, then the relative positions ``(..., dim)``, unnormalised."""
        kept = raw if len(self.kept) == self.raw_dim else raw[..., self.kept]
        return torch.cat([kept, *(raw[..., a] - raw[..., b] for a, b in self.pairs)], dim=-1)

    def forward(self, raw: Tensor) -> Tensor:
        """``(..., raw_dim)`` -> ``(..., dim)``; or the actor's prefix ``(..., actor_raw_dim)`` -> its
        normalised prefix (the actor reads no privileged state, so none of it is derived)."""
        n = raw.shape[-1]
        if n == self.raw_dim:
            raw = self.derived(raw)
            n = self.dim
        elif n != self.actor_raw_dim:
            raise ValueError(f"raw state of width {n}: expected {self.raw_dim} (or {self.actor_raw_dim})")
        x = (raw - self.mean[:n]) / self.std[:n]
        return x.clamp(-self.clip, self.clip) if self.clip else x


def _stat(stats: dict[str, dict[str, Any]], key: str, name: str) -> Tensor:
    if key not in stats or name not in stats[key]:
        raise ConfigError(f"the dataset statistics have no {name} of {key}: recompute the dataset's stats")
    return torch.as_tensor(np.asarray(stats[key][name], dtype=np.float32)).reshape(-1)


@torch.no_grad()
def soft_update(net: nn.Module, target: nn.Module, tau: float) -> None:
    """Polyak averaging, target <- target + tau * (net - target): one foreach kernel over all tensors."""
    torch._foreach_lerp_(list(target.parameters()), [p.detach() for p in net.parameters()], tau)


def adam(params, lr: float, **kwargs) -> torch.optim.Adam:
    """Adam with the fused kernel: on CPU the per-tensor loop cost ~2.5 of a ~23 ms PickAndPlace update."""
    return torch.optim.Adam(params, lr=lr, fused=True, **kwargs)


def mlp(in_dim: int, out_dim: int, hidden: list[int], layer_norm: bool = False) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(in_dim, h), *([nn.LayerNorm(h)] if layer_norm else []), nn.ReLU()]
        in_dim = h
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


class CriticEnsemble(nn.Module):
    """``num_critics`` Q-networks computed as one batched module (their weights stacked, one ``baddbmm`` per
    layer): 2 is TD3's and SAC's twin critics, more is an RLPD/REDQ ensemble at little more than one
    network's Python overhead. ``forward`` returns ``(num_critics, ...)``."""

    def __init__(
        self, obs_dim: int, action_dim: int, hidden: list[int], num_critics: int = 2, layer_norm: bool = False
    ):
        super().__init__()
        dims = [obs_dim + action_dim, *hidden, 1]
        self.num_critics = num_critics
        self.layer_norm = layer_norm
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in itertools.pairwise(dims):
            # nn.Linear's initialisation, independently per critic
            bound = 1.0 / np.sqrt(fan_in)
            self.weights.append(
                nn.Parameter(torch.empty(num_critics, fan_in, fan_out).uniform_(-bound, bound))
            )
            self.biases.append(nn.Parameter(torch.empty(num_critics, 1, fan_out).uniform_(-bound, bound)))

    def forward(self, obs: Tensor, action: Tensor, first: int | None = None) -> Tensor:
        """``(num_critics, ...)`` values, or of the first ``first`` critics alone (what TD3's actor reads:
        Q1, at half the cost of both)."""
        x = torch.cat([obs, action], dim=-1)
        lead = x.shape[:-1]
        members = self.num_critics if first is None else first
        h = x.reshape(1, -1, x.shape[-1]).expand(members, -1, -1)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = torch.baddbmm(b[:members], h, w[:members])
            if i < last:
                if self.layer_norm:
                    h = nn.functional.layer_norm(h, h.shape[-1:])
                h = torch.relu(h)
        return h.reshape(members, *lead)
