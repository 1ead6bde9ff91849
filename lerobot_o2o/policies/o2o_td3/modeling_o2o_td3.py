"""O2O-TD3 as a LeRobot policy: actor, twin critics and their targets in one module.

The algorithm is TD3+BC (Fujimoto & Gu) with the paper's one change, the schedule (``schedule.py``):

    critic:  y = r + gamma * min(Q1', Q2')(s', clip(pi'(s') + clip(noise)))        (clipped double-Q)
    actor:   - lambda * Q1(s, pi(s)) + bc_weight(t) * (pi(s) - a)^2,  lambda = alpha / mean|Q|
    collect: a = pi(s) + exploration_scale(t) * N(0, exploration_noise)              (in the trainer)

The anchors' techniques are config fields, each off by default (the paper): a critic ensemble with
LayerNorm (``num_critics``, ``critic_layer_norm``; RLPD), the Q-filtered BC term (``bc_q_filter``; Nair et
al.), acting and bootstrapping with the better of the RL and the end-of-offline actor (``best_of_actors``;
IBRL) and hindsight goals (``her_ratio``, applied by the replay buffer; HER).

``bc_weight`` is 1 offline (TD3+BC), falls linearly to 0 over the transition, then 0 (TD3). Every update —
``lerobot-train``'s offline steps and ``lerobot-o2o-train``'s offline and online steps — goes through
:meth:`O2OTD3Policy.td3_loss` on observation *features* (the CURL encoder's output — frozen, the paper's
way, or fine-tuned by the critic loss — plus the normalised robot state; or the normalised state alone in the
state-observation mode).
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch import Tensor, nn
from torch.func import functional_call

from lerobot_o2o.errors import ConfigError
from lerobot_o2o.policies.feature_policy import CriticEnsemble, FeaturePolicy, adam, mlp, soft_update
from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config

if TYPE_CHECKING:
    from lerobot_o2o.policies.batch import Batch


class O2OTD3Policy(FeaturePolicy):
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
        # Set by td3_loss, read by update(): whether this update trained the actor (soft-update the targets),
        # and whether it was a BC-only offline update (copy the actor into its target).
        self._actor_updated = True
        self._copy_actor_target = False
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
    def offline_actor_reads_frozen_encoder(self) -> bool:
        """With ``anchor_frozen_encoder`` and ``best_of_actors``: IBRL's second actor (the anchor) reads the
        frozen end-of-offline encoder when acting and in TD targets too, not only in the anchor's loss."""
        return self.encoder_offline is not None and self.config.best_of_actors and bool(self.anchor_set)

    @torch.no_grad()
    def offline_actor_features(self, batch: dict[str, Tensor]) -> Tensor | None:
        """The end-of-offline actor's input on an observation batch through the frozen end-of-offline
        encoder (centre crop), or None where it reads the policy's own features."""
        if not self.offline_actor_reads_frozen_encoder:
            return None
        return self.observation_features(batch, actor_only=True, encoder=self.encoder_offline)

    @property
    def uses_best_of_actors(self) -> bool:
        """best_of_actors once the end-of-offline actor is frozen (until then both actors are one), or
        throughout with separate_bc_actor (the BC actor is its own from the start)."""
        return self.config.best_of_actors and (bool(self.anchor_set) or self.config.separate_bc_actor)

    def needs_recorded_goals(self, t: int) -> bool:
        """Whether the update at schedule time ``t`` reads the batch's recorded goals beside HER's."""
        cfg = self.config
        return cfg.actor_recorded_goals or (cfg.separate_bc_actor and self.schedule.phase(t) == "offline")

    def better_of(self, features: Tensor, action: Tensor, offline: Tensor | None = None) -> Tensor:
        """IBRL's choice: per sample, ``action`` or the end-of-offline actor's (``offline``, or its
        deterministic action), whichever the critics value more (:meth:`chooses_rl`)."""
        if offline is None:
            offline = self.actor_offline(self.actor_input(features))
        return torch.where(self.chooses_rl(features, action, offline).unsqueeze(-1), action, offline)

    def chooses_rl(self, features: Tensor, action: Tensor, offline: Tensor) -> Tensor:
        """(B,) bool: where IBRL's choice takes the RL ``action`` over the end-of-offline actor's
        ``offline``; with ``best_of_actors_margin``, only where the critics' lower bound on its advantage is
        positive. The critics need their full inputs, so acting with a privileged critic is refused."""
        if features.shape[-1] != self.obs_dim:
            raise ValueError(
                "best_of_actors needs the critics' inputs when acting: not with privileged_critic"
            )
        q = self.critic(features.expand(2, *features.shape), torch.stack([action, offline]))
        if self.config.best_of_actors_margin:
            advantage = q[:, 0] - q[:, 1]  # (num_critics, B)
            return advantage.mean(0) - self.config.best_of_actors_margin * advantage.std(0) > 0
        # pessimistic: the RL actor maximises the critics' estimate, so it lands where they overestimate
        q = q.min(0).values if self.config.best_of_actors_pessimistic else self.actor_value(q)
        return q[1] <= q[0]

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

    @torch.no_grad()
    def freeze_anchor(self) -> None:
        """At the first online update: the end-of-offline actor (and its encoder) become the anchor."""
        if self.actor_offline is None or self.anchor_set:
            return
        if self.config.separate_bc_actor:  # the BC actor is trained: freeze it as it is
            self.actor_offline.requires_grad_(False)
        else:
            self.actor_offline.load_state_dict(self.actor.state_dict())
        if self.encoder_offline is not None:
            self.encoder_offline.load_state_dict(self.encoder.state_dict())
        self.anchor_set.fill_(True)

    @torch.no_grad()
    def anchor_action(self, b: Batch) -> Tensor | None:
        """The anchor's action on a replay batch through the frozen end-of-offline encoder (centre crop), or
        None where the anchor reads the batch's own features (``anchor_frozen_encoder`` off)."""
        if self.encoder_offline is None:
            return None
        self.freeze_anchor()
        return self.actor_offline(self.actor_input(self.frozen_replay_features(b.obs_frames, b.obs)))

    @torch.no_grad()
    def frozen_replay_features(self, frames: Tensor, raw_states: Tensor) -> Tensor:
        """Stored frames and raw states through the frozen end-of-offline encoder (centre crop)."""
        features = self.encoder_offline.encode_maps(frames, self.config.frozen_conv_layers)
        return torch.cat([features, self.state_input(raw_states)], dim=-1)

    def rl_loss(self, b: Batch, t: int, update_actor: bool = True) -> tuple[Tensor, dict[str, float]]:
        """The trainer's update at schedule time ``t`` on a replay batch."""
        cfg, phase = self.config, self.schedule.phase(t)
        offline = phase == "offline"
        finetune = offline or (
            cfg.finetune_encoder_online and not (cfg.freeze_encoder_in_transition and phase == "transition")
        )
        with torch.set_grad_enabled(torch.is_grad_enabled() and finetune):
            obs, next_obs = self.replay_observations(b)
        # the actor at the recorded goals: hindsight goals train the critics only
        recorded = b.recorded_obs is not None and cfg.actor_recorded_goals and b.obs_frames is None
        loss, info = self.td3_loss(
            obs,
            b.action,
            b.reward,
            next_obs,
            b.terminal,
            self.bc_weight(t),
            is_demo=b.is_demo,
            update_actor=update_actor,
            discount=b.discount,
            offline=offline,
            anchor_action=self.anchor_action(b) if self.is_actor_step(update_actor) and not offline else None,
            offline_next_obs=(
                self.frozen_replay_features(b.next_frames, b.next_obs)
                if self.offline_actor_reads_frozen_encoder and not offline
                else None
            ),
            anchor_weight=self.anchor_weight(t),
            after_handover=phase == "online",
            actor_obs=self.stored_features(b.recorded_obs) if recorded else None,
        )
        if cfg.separate_bc_actor and offline and self._actor_updated:
            stored = b.recorded_obs if b.recorded_obs is not None and b.obs_frames is None else None
            loss = loss + self.bc_actor_loss(obs if stored is None else self.stored_features(stored), b, info)
        return loss, info

    def bc_actor_loss(self, obs: Tensor, b: Batch | dict, info: dict[str, float]) -> Tensor:
        """separate_bc_actor's offline loss, on the actor's update schedule: pure BC (with the action
        penalty) on the demo samples of ``obs`` (their recorded goals) -- the pure-BC reference's objective."""
        action, is_demo = (b["action"], b.get("is_demo")) if isinstance(b, dict) else (b.action, b.is_demo)
        pi = self.actor_offline(self.actor_input(obs.detach()))
        demo = torch.ones(len(pi), dtype=torch.bool, device=pi.device) if is_demo is None else is_demo
        bc = (((pi - action) ** 2).mean(-1) * demo.float()).sum() / demo.float().sum().clamp(min=1.0)
        info["bc_actor_mse"] = bc.item()
        return bc + self.config.action_l2 * (pi**2).mean()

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
        discount: Tensor | None = None,
        offline: bool = False,
        anchor_action: Tensor | None = None,
        anchor_weight: float | None = None,
        after_handover: bool = False,
        actor_obs: Tensor | None = None,
        offline_next_obs: Tensor | None = None,
    ) -> tuple[Tensor, dict[str, float]]:
        """Critic loss + (every ``policy_delay`` updates) actor loss, on feature batches.

        ``terminal`` marks true terminal states (no bootstrap); Fetch's time limit is not one. ``valid``
        masks out transitions without a real next observation (the last frame of a dataset episode).
        ``is_demo`` marks demo transitions: with ``bc_on_demos_only`` the BC term averages over those alone.
        ``update_actor=False`` trains the critics alone (the trainer's critic warm-up). ``discount`` (B,)
        replaces gamma per sample for n-step targets (gamma^k; ``reward`` then sums the k rewards).
        ``offline`` with ``offline_objective="bc"``: the actor clones the demos and the critics do not learn.
        ``anchor_action`` (B, A): the anchor's BC target at online transitions when it is not read from ``obs``
        (:meth:`anchor_action`); ``anchor_weight``: its weight (default ``bc_weight``). ``after_handover``:
        the transition is over (the phase "online"), where ``bc_q_filter`` applies. ``actor_obs``: what
        the actor's loss (and the Q filter) reads instead of ``obs`` (``actor_recorded_goals``).
        ``offline_next_obs``: what the end-of-offline actor reads at the next states in IBRL's TD target
        instead of ``next_obs`` (``anchor_frozen_encoder``).
        """
        cfg = self.config
        if offline and cfg.offline_objective == "bc":
            bc = ((self.actor(self.actor_input(obs)) - action) ** 2).mean()
            self._actor_updated = False  # the critics and their targets stay at their initialisation
            self._copy_actor_target = True  # ... the actor's target follows the cloned actor exactly
            return bc, {"bc_mse": bc.item(), "bc_weight": 1.0}
        with torch.no_grad():
            next_action = self.smoothed(self.actor_target(self.actor_input(next_obs)))
            if self.uses_best_of_actors and not offline:
                # IBRL bootstraps with the better of the two actors' (smoothed) actions
                reads = next_obs if offline_next_obs is None else offline_next_obs
                offline_action = self.smoothed(self.actor_offline(self.actor_input(reads)))
                both = self.critic_target(
                    next_obs.expand(2, *next_obs.shape), torch.stack([next_action, offline_action])
                )
                both = self.target_value(both)
                next_value = both.max(0).values
                target_rl_share = (both[0] >= both[1]).float().mean().item()
            else:
                next_value = self.target_value(self.critic_target(next_obs, next_action))
            y = self.td_target(reward, terminal, next_value, discount)
        critic_loss, q = self.critic_loss(obs, action, y, valid)
        info = {"critic_loss": critic_loss.item(), "q_mean": q[0].mean().item(), "bc_weight": bc_weight}
        if self.uses_best_of_actors and not offline:  # how often the RL actor's action made the TD target
            info["target_rl_share"] = target_rl_share
        if cfg.conservative_weight:
            gap = self.conservative_gap(obs, action, valid)
            critic_loss = critic_loss + cfg.conservative_weight * gap
            info["conservative_gap"] = gap.item()
        loss = critic_loss

        self._actor_updated = self.is_actor_step(update_actor)
        if self._actor_updated:
            q_data = q.detach()  # Q(s, a_data) for the Q filter: the critic loss's own forward pass
            if actor_obs is not None:  # actor_recorded_goals: the actor reads the goals as recorded
                obs = actor_obs
                with torch.no_grad():
                    q_data = self.critic(obs, action)
            obs = obs.detach()  # a fine-tuned encoder learns from the critic alone (FERM/CURL/DrQ)
            pi = self.actor(self.actor_input(obs))
            # Q through detached critic weights: the actor loss must not move the critics.
            frozen = {k: v.detach() for k, v in self.critic.named_parameters()}
            q_pi = self.actor_value(
                functional_call(self.critic, frozen, (obs, pi), {"first": self.actor_critics})
            )
            alpha = cfg.alpha if cfg.offline_alpha is None or not offline else cfg.offline_alpha
            lam = alpha / max(q_pi.abs().mean().item(), cfg.q_scale_floor, 1e-6)
            # The BC term: towards the demos' actions at demo samples (Q-filtered online) and, with the
            # anchor, towards the frozen end-of-offline actor's at online samples. The anchor fades with
            # f(t) itself; the demo part never below bc_weight_floor (rl_loss passes both weights).
            demo = is_demo if is_demo is not None else torch.ones_like(q_pi, dtype=torch.bool)
            anchored = cfg.anchor_offline_actor and not offline and is_demo is not None
            target, counted = action, demo if cfg.bc_on_demos_only or anchored else torch.ones_like(demo)
            if anchored:
                self.freeze_anchor()  # the first online update: freeze the end-of-offline actor
                with torch.no_grad():
                    anchor = (
                        self.actor_offline(self.actor_input(obs)) if anchor_action is None else anchor_action
                    )
                target = torch.where(demo.unsqueeze(-1), action, anchor)
            # the mean over the samples BC covers (all of the batch with the anchor); the filter below
            # drops terms, not weight
            denominator = (torch.ones_like(demo) if anchored else counted).float().sum().clamp(min=1.0)
            if cfg.bc_q_filter and after_handover:  # Nair et al.: clone a demo only where critics prefer it
                with torch.no_grad():
                    counted = counted & (self.actor_value(q_data) > q_pi)
            sq = ((pi - target) ** 2).mean(dim=-1)
            bc = (sq * counted.float()).sum() / denominator
            actor_loss = -lam * q_pi.mean() + bc_weight * bc  # <- the O2O change: bc_weight(t)
            if anchored:
                anchor_mse = (sq * (~demo).float()).sum() / denominator
                actor_loss = actor_loss + (bc_weight if anchor_weight is None else anchor_weight) * anchor_mse
                info["anchor_mse"] = anchor_mse.item()
                bc = bc + anchor_mse
            if cfg.action_l2:
                actor_loss = actor_loss + cfg.action_l2 * (pi**2).mean()
            loss = loss + actor_loss
            info |= {"actor_loss": actor_loss.item(), "bc_mse": bc.item(), "lambda": lam}
            if cfg.bc_q_filter:  # the share of the demo samples the filter kept
                info["bc_kept"] = counted.float().sum().item() / demo.float().sum().clamp(min=1.0).item()
        return loss, info

    def conservative_gap(self, obs: Tensor, action: Tensor, valid: Tensor | None) -> Tensor:
        """CQL(H)'s gap, both critics: logsumexp of Q over uniform actions and pi(s), minus Q(s, a_data)."""
        n, (b, d) = self.config.conservative_actions, obs.shape
        with torch.no_grad():
            candidates = torch.cat(
                [
                    torch.rand(b, n, self.action_dim, device=obs.device) * 2 - 1,
                    self.actor(self.actor_input(obs))[:, None],
                ],
                dim=1,
            )
        q = self.critic(obs[:, None].expand(b, n + 1, d).reshape(-1, d), candidates.reshape(b * (n + 1), -1))
        q_data = self.critic(obs, action)
        gap = (q.view(len(q), b, -1).logsumexp(-1) - q_data).sum(0)
        valid = torch.ones_like(gap) if valid is None else valid.float()
        return (gap * valid).sum() / valid.sum().clamp(min=1.0)

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, float]]:
        """``lerobot-train``'s offline step: the batch holds (o_t, o_t+1) pairs (observation_delta_indices)."""
        t, inputs = int(self.num_updates) + 1, self.lerobot_train_batch(batch)
        offline = t <= self.config.offline_steps
        loss, info = self.td3_loss(**inputs, bc_weight=self.bc_weight(t), offline=offline)
        if self.config.separate_bc_actor and offline and self._actor_updated:
            loss = loss + self.bc_actor_loss(inputs["obs"], inputs, info)  # (the dataset holds demos only)
        return loss, info

    def update(self) -> None:
        """After each optimizer step: count it, and soft-update the targets when the actor was updated."""
        if self._copy_actor_target:
            self.actor_target.load_state_dict(self.actor.state_dict())
            self._copy_actor_target = False
        elif self._actor_updated:
            soft_update(self.actor, self.actor_target, self.config.tau)
            soft_update(self.critic, self.critic_target, self.config.tau)
            self.update_encoder_target()
        self.num_updates += 1
