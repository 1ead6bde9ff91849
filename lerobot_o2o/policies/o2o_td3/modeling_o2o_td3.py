"""O2O-TD3 as a LeRobot policy: actor, twin critics and their targets in one module.

The algorithm is TD3+BC (Fujimoto & Gu) with the paper's one change, the schedule (``schedule.py``):

    critic:  y = r + gamma * min(Q1', Q2')(s', clip(pi'(s') + clip(noise)))        (clipped double-Q)
    actor:   - lambda * Q1(s, pi(s)) + f(t) * (pi(s) - a)^2,  lambda = alpha / mean|Q|
    collect: a = pi(s) + g(t) * N(0, exploration_noise)                             (in the trainer)

f(t) (``bc_weight``) is 1 offline (TD3+BC), falls linearly to 0 over the transition, then 0 (TD3); g(t) =
1 - f(t). Every update, ``lerobot-train``'s offline steps and ``lerobot-o2o-train``'s offline and online
steps alike, is :meth:`O2OTD3Policy.loss` on a feature batch, whose :meth:`~O2OTD3Policy.td3_loss` is the
method. The anchors' techniques are config fields, each off by default (the paper): the demo-driven pieces
(the offline actor, IBRL's actor selection, the anchor, the Q filter) in ``demo_driven.py``, a critic
ensemble with LayerNorm (``num_critics``, ``critic_layer_norm``; RLPD) and hindsight goals (``her_ratio``,
applied by the replay buffer; HER).
"""

from __future__ import annotations

import copy
import dataclasses
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch import Tensor, nn
from torch.func import functional_call

from lerobot_o2o.errors import ConfigError
from lerobot_o2o.policies.feature_policy import FeaturePolicy
from lerobot_o2o.policies.networks import CriticEnsemble, adam, mlp, soft_update
from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config
from lerobot_o2o.policies.o2o_td3.demo_driven import DemoDriven

if TYPE_CHECKING:
    from lerobot_o2o.policies.batch import Batch


class O2OTD3Policy(DemoDriven, FeaturePolicy):
    config_class = O2OTD3Config
    name = "o2o_td3"

    def __init__(self, config: O2OTD3Config, dataset_stats: Any = None, **kwargs: Any):
        super().__init__(config, dataset_stats)
        if config.her_ratio and "observation.environment_state" not in config.actor_state_keys:
            raise ConfigError(
                "her_ratio relabels the goal, which must be a vector input of the actor "
                "(observation.environment_state): set her_ratio=0 for pixel policies, or give them the goal "
                "as a vector (goal_vector=true)"
            )
        self.actor = nn.Sequential(mlp(self.actor_obs_dim, self.action_dim, config.hidden_dims), nn.Tanh())
        self.critic = CriticEnsemble(
            self.obs_dim, self.action_dim, config.hidden_dims, config.num_critics, config.critic_layer_norm
        )
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        # The end-of-offline actor, frozen: the BC target at online states (anchor_offline_actor) and the
        # second actor of best_of_actors. Part of the state dict, so a resumed run keeps it.
        self.actor_offline = None
        if config.anchor_offline_actor or config.best_of_actors:
            # (separate_bc_actor: its own initialisation, trained offline by BC)
            self.actor_offline = (
                nn.Sequential(mlp(self.actor_obs_dim, self.action_dim, config.hidden_dims), nn.Tanh())
                if config.separate_bc_actor
                else copy.deepcopy(self.actor).requires_grad_(False)
            )
            self.register_buffer("anchor_set", torch.zeros((), dtype=torch.bool))
        # ... and, with anchor_frozen_encoder, the end-of-offline encoder it reads (set with the anchor).
        self.encoder_offline = None
        if self.actor_offline is not None and config.anchor_frozen_encoder and self.stores_encoder_input:
            self.encoder_offline = copy.deepcopy(self.encoder).requires_grad_(False)
        # Critic updates so far (saved with the policy: policy_delay counts across a resume).
        self.register_buffer("num_updates", torch.zeros((), dtype=torch.long))
        # What update() does to the targets after the optimizer step of the loss just computed (LeRobot's
        # update() takes no argument): "soft" after an actor step, "copy_actor" after a BC-only offline
        # update (BC -> TD3), None after a critic-only step.
        self.target_update: str | None = "soft"
        self.schedule = config.schedule

    def load_state_dict(self, state_dict, strict: bool = True, assign: bool = False):
        if self.encoder_offline is not None and not any(k.startswith("encoder_offline.") for k in state_dict):
            # a checkpoint written without anchor_frozen_encoder (a branch from a run without it): the copy
            # starts as the checkpoint's encoder, which is the end-of-offline one until the anchor is set
            copies = {
                f"encoder_offline.{k[8:]}": v for k, v in state_dict.items() if k.startswith("encoder.")
            }
            state_dict = {**state_dict, **copies}
        result = super().load_state_dict(state_dict, strict=strict, assign=assign)
        if self.config.separate_bc_actor and self.anchor_set:  # a resumed online run: the BC actor is frozen
            self.actor_offline.requires_grad_(False)
        return result

    # -- acting ------------------------------------------------------------------------------------
    @torch.no_grad()
    def act(self, features: Tensor, offline_features: Tensor | None = None) -> Tensor:
        """Deterministic action from features (evaluation, lerobot-eval); ``offline_features``: what the
        end-of-offline actor reads instead of ``features`` (:meth:`offline_actor_features`)."""
        action = self.actor(self.actor_input(features))
        if not self.uses_best_of_actors:
            return action
        offline = None if offline_features is None else self.actor_offline(self.actor_input(offline_features))
        return self.better_of(features, action, offline)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor]) -> Tensor:
        self.eval()
        self.check_observation(batch)
        return self.act(self.observation_features(batch, actor_only=True), self.offline_actor_features(batch))

    @property
    def actor_critics(self) -> int | None:
        """How many critics the actor's value needs: Q1 alone for the twins, all of an ensemble."""
        return 1 if self.config.num_critics == 2 else None

    def actor_value(self, q: Tensor) -> Tensor:
        """What the actor maximises from ``(num_critics, ...)`` values: Q1 for TD3's twin critics, the
        ensemble's mean for more (RLPD)."""
        return q[0] if self.config.num_critics == 2 else q.mean(0)

    def target_value(self, q: Tensor) -> Tensor:
        """The TD target's value from ``(num_critics, ...)`` target values: the min of both critics (TD3),
        or of a random pair of the ensemble (RLPD)."""
        if self.config.num_critics > 2:
            q = q[torch.randperm(self.config.num_critics, device=q.device)[:2]]
        return q.min(0).values

    def smoothed(self, action: Tensor) -> Tensor:
        """TD3's target-policy smoothing: clipped Gaussian noise, then the action box."""
        noise = (torch.randn_like(action) * self.config.policy_noise).clamp(
            -self.config.noise_clip, self.config.noise_clip
        )
        return (action + noise).clamp(-1.0, 1.0)

    @torch.no_grad()
    def explore(
        self, features: Tensor, t: int, rng: np.random.Generator, offline_features: Tensor | None = None
    ) -> np.ndarray:
        """The behaviour policy online: pi(s) + exploration_scale(t) * N(0, exploration_noise), clipped (or,
        with probability exploration_scale(t) * random_action_prob, a uniform random action). With
        best_of_actors this proposal competes with the end-of-offline actor's (noised the same way), and
        the critics pick (IBRL). ``offline_features``: as in :meth:`act`."""
        if self.config.best_of_actors:
            self.freeze_anchor()  # online from the first step: the offline actor is the end-of-offline one
        scale = self.schedule.exploration_scale(t)  # <- the O2O change, second place: g(t)
        action = self.noised(self.actor(self.actor_input(features)).cpu().numpy(), scale, rng)
        # Drawn only when enabled, so runs with the paper's exploration keep their RNG stream.
        if self.config.random_action_prob:
            uniform = rng.random(len(action)) < scale * self.config.random_action_prob
            action[uniform] = rng.uniform(-1.0, 1.0, size=(int(uniform.sum()), action.shape[-1]))
        if self.uses_best_of_actors:
            reads = features if offline_features is None else offline_features
            offline = self.noised(self.actor_offline(self.actor_input(reads)).cpu().numpy(), scale, rng)
            proposals = torch.as_tensor(
                np.stack([action, offline]), dtype=features.dtype, device=features.device
            )
            rl = self.chooses_rl(features, proposals[0], proposals[1])
            self.explore_info = {"rl_share": rl.float().mean().item()}  # how often the RL actor acted
            action = torch.where(rl.unsqueeze(-1), proposals[0], proposals[1]).cpu().numpy()
        return action.astype(np.float32)

    @torch.no_grad()
    def explore_batch(self, batch: dict[str, Tensor], t: int, rng: np.random.Generator) -> np.ndarray:
        if self.config.best_of_actors:
            self.freeze_anchor()  # first, so that the first online step reads the frozen encoder too
        features = self.observation_features(batch)
        return self.explore(features, t, rng, self.offline_actor_features(batch))

    def noised(self, action: np.ndarray, scale: float, rng: np.random.Generator) -> np.ndarray:
        """``action + scale * N(0, exploration_noise)``, clipped to the action box."""
        noise = rng.normal(0.0, self.config.exploration_noise, size=action.shape)
        return np.clip(action + scale * noise, -1.0, 1.0)

    # -- learning ----------------------------------------------------------------------------------
    def make_optimizer(self) -> torch.optim.Optimizer:
        preset = self.config.get_optimizer_preset()  # (lerobot-train builds the preset's own Adam)
        return adam(self.get_optim_params(), preset.lr, betas=preset.betas, eps=preset.eps)

    def is_actor_step(self, update_actor: bool = True) -> bool:
        """Whether this update trains the actor: TD3's delayed policy update (every ``policy_delay``)."""
        return update_actor and int(self.num_updates) % self.config.policy_delay == 0

    # -- the update: a replay batch -> a feature batch -> TD3+BC with f(t) -------------------------------
    def rl_loss(self, b: Batch, t: int, update_actor: bool = True) -> tuple[Tensor, dict[str, float]]:
        """``lerobot-o2o-train``'s update at schedule time ``t`` on a replay batch."""
        return self.loss(self.feature_batch(b, t, update_actor), t, update_actor)

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, float]]:
        """``lerobot-train``'s step: the batch holds (o_t, o_t+1) pairs (observation_delta_indices)."""
        return self.loss(self.lerobot_train_batch(batch), int(self.num_updates) + 1)

    def loss(self, b: Batch, t: int, update_actor: bool = True) -> tuple[Tensor, dict[str, float]]:
        """The update on a feature batch: TD3+BC (:meth:`td3_loss`), and offline the separate BC actor's
        own loss; or, offline in the BC -> TD3 baseline, BC alone."""
        offline = self.schedule.phase(t) == "offline"
        if offline and self.config.offline_objective == "bc":
            return self.clone_demos(b)
        loss, info = self.td3_loss(b, t, update_actor)
        if self.config.separate_bc_actor and offline and "actor_loss" in info:  # an actor step
            loss = loss + self.bc_actor_loss(b, info)
        return loss, info

    def td3_loss(self, b: Batch, t: int, update_actor: bool = True) -> tuple[Tensor, dict[str, float]]:
        """TD3+BC at schedule time ``t`` on a feature batch: the critics' TD loss and, every ``policy_delay``
        updates, the actor's, -lambda * Q1(s, pi(s)) + f(t) * BC. ``b.valid`` masks transitions without a real
        next observation; ``b.discount`` is gamma^k for n-step targets; ``b.recorded_obs``, with
        ``trials.actor_recorded_goals``, is what the actor reads instead of the hindsight goals."""
        cfg, offline = self.config, self.schedule.phase(t) == "offline"
        with torch.no_grad():
            next_action = self.smoothed(self.actor_target(self.actor_input(b.next_obs)))
            next_value, extra = self.next_value(b, next_action, offline)
            y = self.td_target(b.reward, b.terminal, next_value, b.discount)
        critic_loss, q = self.critic_loss(b.obs, b.action, y, b.valid)
        info = {
            "critic_loss": critic_loss.item(),
            "q_mean": q[0].mean().item(),
            "bc_weight": self.bc_weight(t),
        }
        info |= extra
        if cfg.trials.conservative_weight:
            critic_loss = critic_loss + cfg.trials.conservative_weight * self.conservative_gap(b, info)
        self.target_update = "soft" if self.is_actor_step(update_actor) else None
        if self.target_update is None:
            return critic_loss, info
        obs, q_data = b.obs, q.detach()  # Q(s, a_data) for the Q filter: the critic loss's own forward pass
        if cfg.trials.actor_recorded_goals and b.recorded_obs is not None:
            obs = b.recorded_obs
            with torch.no_grad():
                q_data = self.critic(obs, b.action)
        obs = obs.detach()  # a fine-tuned encoder learns from the critic alone (FERM/CURL/DrQ)
        pi = self.actor(self.actor_input(obs))
        frozen = {k: v.detach() for k, v in self.critic.named_parameters()}  # the actor must not move Q
        q_pi = self.actor_value(
            functional_call(self.critic, frozen, (obs, pi), {"first": self.actor_critics})
        )
        alpha = cfg.alpha if cfg.trials.offline_alpha is None or not offline else cfg.trials.offline_alpha
        lam = alpha / max(q_pi.abs().mean().item(), cfg.q_scale_floor, 1e-6)
        bc, anchor = self.bc_terms(b, obs, pi, q_pi, q_data, t, info)
        actor_loss = -lam * q_pi.mean() + self.bc_weight(t) * bc  # <- the O2O change: f(t)
        if anchor is not None:
            actor_loss = actor_loss + self.anchor_weight(t) * anchor
            info["anchor_mse"], bc = anchor.item(), bc + anchor
        if cfg.action_l2:
            actor_loss = actor_loss + cfg.action_l2 * (pi**2).mean()
        info |= {"actor_loss": actor_loss.item(), "bc_mse": bc.item(), "lambda": lam}
        return critic_loss + actor_loss, info

    def next_value(self, b: Batch, next_action: Tensor, offline: bool) -> tuple[Tensor, dict[str, float]]:
        """V(s') of the TD target: TD3's clipped double Q at the target actor's smoothed action, or online
        with best_of_actors the better of that and the offline actor's (IBRL); also how often the RL
        actor's action won."""
        if offline or not self.uses_best_of_actors:
            return self.target_value(self.critic_target(b.next_obs, next_action)), {}
        reads = b.next_obs if b.offline_next_obs is None else b.offline_next_obs
        offline_action = self.smoothed(self.actor_offline(self.actor_input(reads)))
        both = self.critic_target(
            b.next_obs.expand(2, *b.next_obs.shape), torch.stack([next_action, offline_action])
        )
        both = self.target_value(both)
        return both.max(0).values, {"target_rl_share": (both[0] >= both[1]).float().mean().item()}

    def clone_demos(self, b: Batch) -> tuple[Tensor, dict[str, float]]:
        """The BC -> TD3 baseline's offline phase: the actor clones the demos, the critics wait."""
        bc = ((self.actor(self.actor_input(b.obs)) - b.action) ** 2).mean()
        # the critics and their targets stay at their initialisation; the actor's target follows the clone
        self.target_update = "copy_actor"
        return bc, {"bc_mse": bc.item(), "bc_weight": 1.0}

    def conservative_gap(self, b: Batch, info: dict[str, float]) -> Tensor:
        """CQL(H)'s gap, all critics: logsumexp of Q over uniform actions and pi(s), minus Q(s, a_data)."""
        n, (size, d) = self.config.trials.conservative_actions, b.obs.shape
        with torch.no_grad():
            uniform = torch.rand(size, n, self.action_dim, device=b.obs.device) * 2 - 1
            candidates = torch.cat([uniform, self.actor(self.actor_input(b.obs))[:, None]], dim=1)
        obs = b.obs[:, None].expand(size, n + 1, d).reshape(-1, d)
        q = self.critic(obs, candidates.reshape(size * (n + 1), -1))
        gap = (q.view(len(q), size, -1).logsumexp(-1) - self.critic(b.obs, b.action)).sum(0)
        valid = torch.ones_like(gap) if b.valid is None else b.valid.float()
        gap = (gap * valid).sum() / valid.sum().clamp(min=1.0)
        info["conservative_gap"] = gap.item()
        return gap

    def feature_batch(self, b: Batch, t: int, update_actor: bool = True) -> Batch:
        """A replay batch's stored features (or, fine-tuning, frames through the encoder, with gradient where
        it learns at ``t``) as the feature batch the loss reads, with the offline actor's frozen-encoder
        inputs where ``anchor_frozen_encoder`` needs them."""
        cfg, phase = self.config, self.schedule.phase(t)
        trials = cfg.trials
        finetune = phase == "offline" or (
            trials.finetune_encoder_online
            and not (trials.freeze_encoder_in_transition and phase == "transition")
        )
        with torch.set_grad_enabled(torch.is_grad_enabled() and finetune):
            obs, next_obs = self.replay_observations(b)
        offline_obs = offline_next_obs = None
        if self.encoder_offline is not None and phase != "offline" and self.is_actor_step(update_actor):
            self.freeze_anchor()
            offline_obs = self.frozen_replay_features(b.obs_frames, b.obs, b.obs_cached)
        if self.offline_actor_reads_frozen_encoder and phase != "offline":
            offline_next_obs = self.frozen_replay_features(b.next_frames, b.next_obs, b.next_cached)
        recorded = (
            None
            if b.recorded_obs is None or b.obs_frames is not None
            else self.stored_features(b.recorded_obs)
        )
        return dataclasses.replace(
            b,
            obs=obs,
            next_obs=next_obs,
            recorded_obs=recorded,
            offline_obs=offline_obs,
            offline_next_obs=offline_next_obs,
        )

    def schedule_values(self, t: int) -> dict[str, float | str]:
        return {
            "phase": self.schedule.phase(t),
            "bc_weight": self.bc_weight(t),
            "exploration_scale": self.schedule.exploration_scale(t),
        }

    def anchor_weight(self, t: int) -> float:
        """The anchor's weight: f(t) itself (bc_weight_floor holds the demo term only), 0 for TD3 -> TD3."""
        return 0.0 if self.config.offline_objective == "td3" else self.schedule.bc_weight(t)

    def bc_weight(self, t: int) -> float:
        """f(t) (no lower than ``bc_weight_floor``), or 0 throughout for the TD3 -> TD3 baseline."""
        if self.config.offline_objective == "td3":
            return 0.0
        return max(self.schedule.bc_weight(t), self.config.bc_weight_floor)

    def update(self) -> None:
        """After each optimizer step: count it, and soft-update the targets when the actor was updated."""
        if self.target_update == "copy_actor":
            self.actor_target.load_state_dict(self.actor.state_dict())
            self.target_update = None
        elif self.target_update == "soft":
            soft_update(self.actor, self.actor_target, self.config.tau)
            soft_update(self.critic, self.critic_target, self.config.tau)
            self.update_encoder_target()
        self.num_updates += 1
