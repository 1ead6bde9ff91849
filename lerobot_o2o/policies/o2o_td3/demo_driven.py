"""The demo-driven pieces of O2O-TD3, each off by default (the paper) and on in the shipped recipe:

- the offline actor: the actor the offline phase leaves, frozen at the first online update (``actor_offline``;
  with ``separate_bc_actor`` a second actor trained offline by pure BC, IBRL's BC actor);
- actor selection (IBRL, ``best_of_actors``): act and bootstrap with whichever of the RL actor's and the
  offline actor's actions the critics value more (with ``best_of_actors_margin``, the RL action only where
  the critics' lower bound on its advantage is positive);
- the anchor (``anchor_offline_actor``): online, the BC term pulls towards the offline actor's action at
  online samples, the demos' at demo samples;
- the Q filter (``bc_q_filter``, Nair et al.): after the hand-over a demo action is cloned only where the
  critics value it above the actor's.

A mixin of :class:`O2OTD3Policy` (``modeling_o2o_td3.py``), whose ``td3_loss`` calls ``bc_terms``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import TYPE_CHECKING

import torch
from torch import Tensor

if TYPE_CHECKING:
    from lerobot_o2o.policies.batch import Batch


class DemoDriven:
    """The offline actor, actor selection, the anchor and the Q filter (see the module's docstring)."""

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
        return cfg.trials.actor_recorded_goals or (
            cfg.separate_bc_actor and self.schedule.phase(t) == "offline"
        )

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
        q = q.min(0).values if self.config.trials.best_of_actors_pessimistic else self.actor_value(q)
        return q[1] <= q[0]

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
    def frozen_replay_features(
        self, frames: Tensor, raw_states: Tensor, cached: Tensor | None = None
    ) -> Tensor:
        """Stored frames and raw states through the frozen end-of-offline encoder (centre crop); ``cached``:
        the frames' image features as the buffer kept them (:meth:`frame_cache_encoder`)."""
        if cached is None:
            cached = self.encoder_offline.encode_maps(frames, self.config.frozen_conv_layers)
        return torch.cat([cached, self.state_input(raw_states)], dim=-1)

    def frame_cache_encoder(self) -> Callable[[Tensor], Tensor] | None:
        """Once the anchor is set, the frozen end-of-offline encoder on a stored frame: a fixed function of
        the frame that every update would otherwise run on up to two batches (17% of a pixel update:
        docs/benchmarks.md)."""
        if self.encoder_offline is None or not self.anchor_set:
            return None
        return functools.partial(self.encoder_offline.encode_maps, layers=self.config.frozen_conv_layers)

    def bc_terms(
        self, b: Batch, obs: Tensor, pi: Tensor, q_pi: Tensor, q_data: Tensor, t: int, info: dict[str, float]
    ) -> tuple[Tensor, Tensor | None]:
        """The BC term's two parts, each a mean over the samples BC covers: towards the demos' actions at demo
        samples (Q-filtered after the hand-over: :meth:`q_filter`), and online with the anchor towards the
        frozen offline actor's at online samples (None without the anchor)."""
        cfg, phase = self.config, self.schedule.phase(t)
        demo = b.is_demo if b.is_demo is not None else torch.ones_like(q_pi, dtype=torch.bool)
        anchored = cfg.anchor_offline_actor and phase != "offline" and b.is_demo is not None
        target, counted = b.action, demo if cfg.trials.bc_on_demos_only or anchored else torch.ones_like(demo)
        if anchored:
            target = torch.where(demo.unsqueeze(-1), b.action, self.anchor_action(b, obs))
        # the mean over all the samples BC covers (the batch, with the anchor): the filter drops terms, not weight
        denominator = (torch.ones_like(demo) if anchored else counted).float().sum().clamp(min=1.0)
        if cfg.bc_q_filter and phase == "online":
            counted = counted & self.q_filter(q_data, q_pi)
        sq = ((pi - target) ** 2).mean(dim=-1)
        bc = (sq * counted.float()).sum() / denominator
        if cfg.bc_q_filter:  # the share of the demo samples the filter kept
            info["bc_kept"] = counted.float().sum().item() / demo.float().sum().clamp(min=1.0).item()
        return bc, (sq * (~demo).float()).sum() / denominator if anchored else None

    @torch.no_grad()
    def q_filter(self, q_data: Tensor, q_pi: Tensor) -> Tensor:
        """(B,) bool, Nair et al.'s Q filter: where the critics value the data's action above the actor's."""
        return self.actor_value(q_data) > q_pi

    @torch.no_grad()
    def anchor_action(self, b: Batch, obs: Tensor) -> Tensor:
        """The anchor's BC target: the frozen offline actor's action, read through the frozen end-of-offline
        encoder where ``anchor_frozen_encoder`` made ``b.offline_obs``, else at ``obs``."""
        self.freeze_anchor()  # (the first online update freezes the offline actor)
        return self.actor_offline(self.actor_input(obs if b.offline_obs is None else b.offline_obs))

    def bc_actor_loss(self, b: Batch, info: dict[str, float]) -> Tensor:
        """separate_bc_actor's offline loss, on the actor's update schedule: pure BC (with the action penalty)
        on the demo samples at their recorded goals, the pure-BC reference's objective."""
        obs = b.obs if b.recorded_obs is None else b.recorded_obs
        pi = self.actor_offline(self.actor_input(obs.detach()))
        demo = torch.ones(len(pi), dtype=torch.bool, device=pi.device) if b.is_demo is None else b.is_demo
        bc = (((pi - b.action) ** 2).mean(-1) * demo.float()).sum() / demo.float().sum().clamp(min=1.0)
        info["bc_actor_mse"] = bc.item()
        return bc + self.config.action_l2 * (pi**2).mean()
