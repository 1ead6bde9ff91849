"""FERM's SAC as a LeRobot policy: squashed-Gaussian actor, twin critics and their targets, temperature.

CleanRL/CURL-SAC in a few lines, on the same observation features as O2O-TD3 (frozen CURL encoder + state,
or states alone):

    critic:  y = r + gamma * (min(Q1', Q2')(s', a') - alpha * log pi(a'|s')),  a' ~ pi(.|s')
    actor:   alpha * log pi(a|s) - min(Q1, Q2)(s, a),  a ~ pi(.|s)          (every actor_update_freq)
    alpha:   -log(alpha) * (log pi(a|s) + target_entropy)                   (with the actor)

LeRobot's own SAC (``lerobot.rl.algorithms.sac`` + ``gaussian_actor``) is built around its dict-observation
encoder and a full-covariance ``MultivariateNormal``; on precomputed feature vectors reusing it would mean
wrapping features back into observation dicts, so the few lines are written here and the two are compared
update-for-update in ``benchmarks/throughput.py``.
"""

from __future__ import annotations

import copy
import math
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.func import functional_call

from lerobot_o2o.policies.feature_policy import FeaturePolicy
from lerobot_o2o.policies.ferm_sac.configuration_ferm_sac import FermSACConfig
from lerobot_o2o.policies.networks import CriticEnsemble, adam, mlp, soft_update

if TYPE_CHECKING:
    from lerobot_o2o.policies.batch import Batch


class SquashedGaussianActor(nn.Module):
    def __init__(
        self, obs_dim: int, action_dim: int, hidden: list[int], log_std_min: float, log_std_max: float
    ):
        super().__init__()
        self.net = mlp(obs_dim, 2 * action_dim, hidden)
        self.log_std_min, self.log_std_max = log_std_min, log_std_max

    def forward(self, obs: Tensor, eps: Tensor | None = None) -> tuple[Tensor, Tensor, Tensor]:
        """(sampled action, its log-prob, deterministic action). ``eps`` ~ N(0, 1) may be given."""
        mu, log_std = self.net(obs).chunk(2, dim=-1)
        # CURL-SAC bounds log std smoothly into [min, max]
        log_std = self.log_std_min + 0.5 * (self.log_std_max - self.log_std_min) * (torch.tanh(log_std) + 1)
        eps = torch.randn_like(mu) if eps is None else eps
        u = mu + log_std.exp() * eps
        action = torch.tanh(u)
        # log N(u; mu, std) - sum log(1 - tanh(u)^2), the latter in its stable form
        log_prob = (-0.5 * eps**2 - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        log_prob = log_prob - (2 * (math.log(2) - u - F.softplus(-2 * u))).sum(-1)
        return action, log_prob, torch.tanh(mu)


class FermSACPolicy(FeaturePolicy):
    config_class = FermSACConfig
    name = "ferm_sac"

    def __init__(self, config: FermSACConfig, dataset_stats: Any = None, **kwargs: Any):
        super().__init__(config, dataset_stats)
        cfg = config
        self.actor = SquashedGaussianActor(
            self.obs_dim, self.action_dim, cfg.hidden_dims, cfg.log_std_min, cfg.log_std_max
        )
        self.critic = CriticEnsemble(self.obs_dim, self.action_dim, cfg.hidden_dims)  # twin critics
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.tensor(math.log(cfg.init_temperature)))
        self.target_entropy = -float(self.action_dim) if cfg.target_entropy is None else cfg.target_entropy
        self.register_buffer("num_updates", torch.zeros((), dtype=torch.long))

    @property
    def alpha(self) -> Tensor:
        return self.log_alpha.exp()

    # -- acting ------------------------------------------------------------------------------------
    @torch.no_grad()
    def act(self, features: Tensor) -> Tensor:
        """The mean action, squashed (evaluation, lerobot-eval)."""
        return self.actor(features)[2]

    @torch.no_grad()
    def explore(self, features: Tensor, t: int, rng: np.random.Generator) -> np.ndarray:
        """A sample of the policy (SAC explores by its own entropy); the noise comes from the trainer's rng."""
        eps = torch.as_tensor(rng.standard_normal((features.shape[0], self.action_dim)), dtype=features.dtype)
        return self.actor(features, eps.to(features.device))[0].cpu().numpy()

    def schedule_values(self, t: int) -> dict[str, float | str]:
        phase = "offline" if t <= self.config.offline_steps else "online"
        return {"phase": phase, "bc_weight": 0.0, "exploration_scale": 1.0}

    # -- learning ----------------------------------------------------------------------------------
    def make_optimizer(self) -> torch.optim.Optimizer:
        cfg = self.config
        groups = [
            {"params": [p for p in self.critic.parameters()], "lr": cfg.critic_lr},
            {"params": [p for p in self.actor.parameters()], "lr": cfg.actor_lr},
            {"params": [self.log_alpha], "lr": cfg.temperature_lr, "betas": (cfg.temperature_beta, 0.999)},
        ]
        if self.encoder is not None and cfg.finetune_encoder:
            trainable = [p for p in self.encoder.parameters() if p.requires_grad]  # frozen_conv_layers
            groups.append({"params": trainable, "lr": cfg.critic_lr})
        return adam(groups, cfg.critic_lr)

    def rl_loss(self, b: Batch, t: int, update_actor: bool = True) -> tuple[Tensor, dict[str, float]]:
        obs, next_obs = self.replay_observations(b)
        return self.sac_loss(obs, b.action, b.reward, next_obs, b.terminal, b.discount, update_actor)

    def sac_loss(
        self,
        obs: Tensor,
        action: Tensor,
        reward: Tensor,
        next_obs: Tensor,
        terminal: Tensor,
        discount: Tensor | None = None,
        update_actor: bool = True,
        valid: Tensor | None = None,
    ) -> tuple[Tensor, dict[str, float]]:
        """Critic + (every ``actor_update_freq``) actor and temperature losses, on feature batches."""
        cfg = self.config
        alpha = self.alpha.detach()
        with torch.no_grad():
            next_action, next_log_prob, _ = self.actor(next_obs)
            target_v = self.critic_target(next_obs, next_action).min(0).values - alpha * next_log_prob
            y = self.td_target(reward, terminal, target_v, discount)
        critic_loss, q = self.critic_loss(obs, action, y, valid)
        loss = critic_loss
        info = {"critic_loss": critic_loss.item(), "q_mean": q[0].mean().item(), "alpha": alpha.item()}

        if update_actor and int(self.num_updates) % cfg.actor_update_freq == 0:
            obs = obs.detach()  # a fine-tuned encoder learns from the critic alone (CURL's detach_encoder)
            pi, log_prob, _ = self.actor(obs)
            frozen = {k: v.detach() for k, v in self.critic.named_parameters()}  # the actor must not move Q
            q_pi = functional_call(self.critic, frozen, (obs, pi)).min(0).values
            actor_loss = (alpha * log_prob - q_pi).mean()
            temperature_loss = -(self.log_alpha * (log_prob.detach() + self.target_entropy)).mean()
            loss = loss + actor_loss + temperature_loss
            info |= {"actor_loss": actor_loss.item(), "entropy": -log_prob.mean().item()}
        return loss, info

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, float]]:
        """``lerobot-train``'s step: the batch holds (o_t, o_t+1) pairs (observation_delta_indices)."""
        b = self.lerobot_train_batch(batch)
        return self.sac_loss(b.obs, b.action, b.reward, b.next_obs, b.terminal, valid=b.valid)

    def update(self) -> None:
        """After each optimizer step: count it, soft-update the critic targets every target_update_freq."""
        if int(self.num_updates) % self.config.target_update_freq == 0:
            soft_update(self.critic, self.critic_target, self.config.critic_tau)
            self.update_encoder_target()
        self.num_updates += 1
