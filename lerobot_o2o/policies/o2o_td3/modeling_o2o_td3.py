"""O2O-TD3 as a LeRobot policy: actor, twin critics and their targets in one module.

The algorithm is TD3+BC (Fujimoto & Gu) with the paper's one change, the schedule (``rl/schedule.py``):

    critic:  y = r + gamma * min(Q1', Q2')(s', clip(pi'(s') + clip(noise)))        (clipped double-Q)
    actor:   - lambda * Q1(s, pi(s)) + bc_weight(t) * (pi(s) - a)^2,  lambda = alpha / mean|Q|
    collect: a = pi(s) + exploration_scale(t) * N(0, exploration_noise)              (in the trainer)

``bc_weight`` is 1 offline (TD3+BC), falls linearly to 0 over the transition, then 0 (TD3). Every update —
``lerobot-train``'s offline steps and ``lerobot-o2o-train``'s offline and online steps — goes through
:meth:`O2OTD3Policy.td3_loss` on observation *features* (the frozen CURL encoder's output, plus the
normalised robot state; or the normalised state alone in the state-observation mode).
"""

from __future__ import annotations

import copy
from typing import Any

import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import Tensor, nn
from torch.func import functional_call

from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config

ACTION = "action"
REWARD = "next.reward"
DONE = "next.done"


def mlp(in_dim: int, out_dim: int, hidden: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(in_dim, h), nn.ReLU()]
        in_dim = h
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


class TwinCritic(nn.Module):
    def __init__(self, obs_dim: int, action_dim: int, hidden: list[int]):
        super().__init__()
        self.q1 = mlp(obs_dim + action_dim, 1, hidden)
        self.q2 = mlp(obs_dim + action_dim, 1, hidden)

    def forward(self, obs: Tensor, action: Tensor) -> tuple[Tensor, Tensor]:
        x = torch.cat([obs, action], dim=-1)
        return self.q1(x).squeeze(-1), self.q2(x).squeeze(-1)


class O2OTD3Policy(PreTrainedPolicy):
    config_class = O2OTD3Config
    name = "o2o_td3"

    def __init__(self, config: O2OTD3Config, dataset_stats: Any = None, **kwargs: Any):
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.encoder = self._make_encoder() if config.uses_pixels else None
        feature_dim = self.encoder.feature_dim if self.encoder is not None else 0
        self.obs_dim = feature_dim + sum(config.input_features[k].shape[0] for k in config.state_keys)
        action_dim = config.action_feature.shape[0]
        self.actor = nn.Sequential(mlp(self.obs_dim, action_dim, config.hidden_dims), nn.Tanh())
        self.critic = TwinCritic(self.obs_dim, action_dim, config.hidden_dims)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        # Critic updates so far (saved with the policy: policy_delay counts across a resume).
        self.register_buffer("num_updates", torch.zeros((), dtype=torch.long))
        self._actor_updated = (
            True  # set by td3_loss: whether this update trained the actor (update() reads it)
        )
        self.schedule = config.schedule

    def _make_encoder(self) -> nn.Module:
        from lerobot_o2o.encoders.config import CurlConfig
        from lerobot_o2o.encoders.features import FrozenEncoder
        from lerobot_o2o.encoders.model import CameraEncoder

        cameras = [k.removeprefix("observation.images.") for k in self.config.camera_keys]
        if self.config.encoder_config is None:  # a fresh policy: the pretrained weights
            frozen = FrozenEncoder.from_pretrained(self.config.encoder_path, cameras=cameras)
            self.config.encoder_config = dict(vars(frozen.config))
            encoder = frozen.module(trainable=self.config.finetune_encoder)
        else:  # reloaded: the architecture from the config, the weights from the policy's own checkpoint
            curl = CurlConfig(**self.config.encoder_config)
            if list(curl.cameras) != cameras:
                raise ValueError(
                    f"the policy's encoder reads cameras {curl.cameras}, its inputs have {cameras}"
                )
            encoder = CameraEncoder(curl).train(self.config.finetune_encoder)
            encoder.requires_grad_(self.config.finetune_encoder)
        return encoder

    # -- observations -------------------------------------------------------------------------------
    def observation_features(self, batch: dict[str, Tensor], random_crop: bool = False) -> Tensor:
        """The actor's and critics' input ``(..., obs_dim)``: encoder features then normalised states."""
        parts = []
        if self.encoder is not None:
            images = {k: batch[k] for k in self.config.camera_keys}
            if self.config.finetune_encoder:
                parts.append(self.encoder(images, random_crop=random_crop))
            else:
                with torch.no_grad():
                    parts.append(self.encoder(images, random_crop=random_crop))
        parts += [batch[k] for k in self.config.state_keys]
        return torch.cat(parts, dim=-1)

    # -- acting ------------------------------------------------------------------------------------
    @torch.no_grad()
    def act(self, features: Tensor) -> Tensor:
        """Deterministic action from features (the trainer adds the scheduled exploration noise)."""
        return self.actor(features)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor]) -> Tensor:
        self.eval()
        return self.act(self.observation_features(batch))

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor]) -> Tensor:
        return self.select_action(batch).unsqueeze(1)

    def reset(self) -> None:
        pass  # no action queue or recurrent state

    # -- learning ----------------------------------------------------------------------------------
    def get_optim_params(self) -> list[nn.Parameter]:
        return [p for p in self.parameters() if p.requires_grad]  # targets (and a frozen encoder) excluded

    def td3_loss(
        self,
        obs: Tensor,
        action: Tensor,
        reward: Tensor,
        next_obs: Tensor,
        terminal: Tensor,
        bc_weight: float,
        valid: Tensor | None = None,
        is_demo: Tensor | None = None,
        update_actor: bool = True,
    ) -> tuple[Tensor, dict[str, float]]:
        """Critic loss + (every ``policy_delay`` updates) actor loss, on feature batches.

        ``terminal`` marks true terminal states (no bootstrap); Fetch's time limit is not one. ``valid``
        masks out transitions without a real next observation (the last frame of a dataset episode).
        ``is_demo`` marks demo transitions: with ``bc_on_demos_only`` the BC term averages over those alone.
        ``update_actor=False`` trains the critics alone (the trainer's critic warm-up).
        """
        cfg = self.config
        valid = torch.ones_like(reward) if valid is None else valid.float()
        with torch.no_grad():
            noise = (torch.randn_like(action) * cfg.policy_noise).clamp(-cfg.noise_clip, cfg.noise_clip)
            next_action = (self.actor_target(next_obs) + noise).clamp(-1.0, 1.0)
            target_q = torch.min(*self.critic_target(next_obs, next_action))
            y = reward + cfg.discount * (1.0 - terminal.float()) * target_q
            if cfg.clip_td_target:
                low, high = (r / (1.0 - cfg.discount) for r in cfg.reward_range)
                y = y.clamp(low, high)
        q1, q2 = self.critic(obs, action)
        n = valid.sum().clamp(min=1.0)
        critic_loss = (((q1 - y) ** 2 + (q2 - y) ** 2) * valid).sum() / n
        info = {"critic_loss": critic_loss.item(), "q_mean": q1.mean().item(), "bc_weight": bc_weight}
        loss = critic_loss

        self._actor_updated = update_actor and int(self.num_updates) % cfg.policy_delay == 0
        if self._actor_updated:
            pi = self.actor(obs)
            # Q through detached critic weights: the actor loss must not move the critics.
            frozen = {k: v.detach() for k, v in self.critic.named_parameters()}
            q_pi = functional_call(self.critic, frozen, (obs, pi))[0]
            lam = cfg.alpha / max(q_pi.abs().mean().item(), cfg.q_scale_floor, 1e-6)
            sq = ((pi - action) ** 2).mean(dim=-1)
            if cfg.bc_on_demos_only and is_demo is not None:
                bc = (sq * is_demo.float()).sum() / is_demo.float().sum().clamp(min=1.0)
            else:
                bc = sq.mean()
            actor_loss = -lam * q_pi.mean() + bc_weight * bc  # <- the O2O change: bc_weight(t)
            loss = loss + actor_loss
            info |= {"actor_loss": actor_loss.item(), "bc_mse": bc.item(), "lambda": lam}
        return loss, info

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, float]]:
        """``lerobot-train``'s offline step: the batch holds (o_t, o_t+1) pairs (observation_delta_indices)."""
        features = self.observation_features(batch, random_crop=self.encoder is not None)  # (B, 2, D)
        pad_key = f"{(self.config.state_keys or self.config.camera_keys)[0]}_is_pad"
        valid = ~batch[pad_key][:, 1] if pad_key in batch else None
        t = int(self.num_updates) + 1
        return self.td3_loss(
            obs=features[:, 0],
            action=batch[ACTION],
            reward=batch[REWARD].float(),
            next_obs=features[:, 1],
            terminal=torch.zeros_like(batch[REWARD]),  # Fetch episodes end by time limit only
            bc_weight=self.schedule.bc_weight(t),
            valid=valid,
        )

    def update(self) -> None:
        """After each optimizer step: count it, and soft-update the targets when the actor was updated."""
        if self._actor_updated:
            tau = self.config.tau
            with torch.no_grad():
                for net, target in ((self.actor, self.actor_target), (self.critic, self.critic_target)):
                    for p, p_target in zip(net.parameters(), target.parameters(), strict=True):
                        p_target.lerp_(p, tau)
        self.num_updates += 1
