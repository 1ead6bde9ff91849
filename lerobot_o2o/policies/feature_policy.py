"""What every policy of this project shares: observations as *features* (a frozen CURL encoder's output plus
the normalised robot state, or the normalised states alone in the state-observation mode).

``FeaturePolicyConfig`` (``feature_config.py``) holds the observation fields and checks; ``FeaturePolicy`` builds the encoder and
turns a LeRobot batch into the ``(..., obs_dim)`` feature vector that actor and critics read. The replay
buffer, trainer and evaluation (``lerobot_o2o.rl``) only talk to this interface, so O2O-TD3 and FERM-SAC
share them. With ``finetune_encoder`` the critic's loss also trains the encoder (FERM): the buffer then keeps
the encoder's input (``replay_frames``) and each update encodes it (``replay_observations``).

Low-dimensional inputs reach the policy *raw* (LeRobot's preprocessor only batches them) and one module,
:class:`StateInput`, turns them into the normalised, clipped vector the networks read — when acting and
when training from the replay buffer, which stores them raw. So train and act see the same numbers, and
hindsight relabelling (HER) can swap the goal in metres before anything is derived from it.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import Tensor, nn

from lerobot_o2o.errors import ConfigError
from lerobot_o2o.policies.batch import Batch
from lerobot_o2o.policies.feature_config import REWARD_RANGE, STATE_KEYS, FeaturePolicyConfig
from lerobot_o2o.policies.loading import check_observation, load_weights
from lerobot_o2o.policies.networks import StateInput, soft_update

__all__ = ["STATE_KEYS", "FeaturePolicy", "FeaturePolicyConfig", "make_feature_policy_pre_post_processors"]


class FeaturePolicy(PreTrainedPolicy):
    """Base of the project's policies: the encoder and the observation features."""

    config_class = FeaturePolicyConfig  # LeRobot requires one; subclasses set their own
    name = "feature_policy"

    def __init__(self, config: FeaturePolicyConfig, dataset_stats: dict[str, dict[str, Any]] | None = None):
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.state_input = StateInput(config, dataset_stats)
        self.encoder = self._make_encoder() if config.uses_pixels else None
        # Fine-tuning: the TD targets read an EMA copy of the encoder (saved with the policy).
        self.encoder_target = None
        if self.encoder is not None and config.finetune_encoder:
            self.encoder_target = copy.deepcopy(self.encoder).requires_grad_(False)
        feature_dim = self.encoder.feature_dim if self.encoder is not None else 0
        self.obs_dim = feature_dim + self.state_input.dim
        # The actor's input: a prefix of the critics' (all of it unless privileged_critic).
        actor_state_dim = self.state_input.dim if config.actor_state_keys == config.state_keys else None
        self.actor_obs_dim = feature_dim + (actor_state_dim or self.state_input.actor_raw_dim)
        self.action_dim = config.action_feature.shape[0]
        # What the last explore() call reports about how it chose (e.g. which actor acted): the trainer
        # averages it into the eval log's explore_* columns.
        self.explore_info: dict[str, float] = {}

    @classmethod
    def from_pretrained(cls, pretrained_name_or_path, *, config=None, **kwargs):
        """LeRobot's, with a local folder saved in an earlier config layout read as it is now
        (``policies/migrate.py``; the same values, so the same policy)."""
        from lerobot_o2o.policies.migrate import upgraded_config

        if config is None:
            config = upgraded_config(pretrained_name_or_path)
        return super().from_pretrained(pretrained_name_or_path, config=config, **kwargs)

    @classmethod
    def _load_as_safetensor(cls, model, model_file: str, map_location: str, strict: bool):
        """LeRobot's weight loading (``from_pretrained``), strict, with a damaged or mismatched file named in
        one line (``policies/loading.py``)."""
        from lerobot.utils.device_utils import resolve_safetensors_device

        return load_weights(model, model_file, resolve_safetensors_device(map_location))

    def check_observation(self, batch: dict[str, Tensor]) -> None:
        """What acting reads has the shapes the policy was trained on (another task's env, another image
        size: one line saying so, not a traceback from inside the networks)."""
        check_observation(self.config, batch, [*self.config.camera_keys, *self.config.actor_state_keys])

    def _make_encoder(self) -> nn.Module:
        from lerobot_o2o.encoders.config import CurlConfig
        from lerobot_o2o.encoders.features import FrozenEncoder
        from lerobot_o2o.encoders.model import CameraEncoder

        cameras = [k.removeprefix("observation.images.") for k in self.config.camera_keys]
        if self.config.encoder_config is None:  # a fresh policy: the pretrained weights
            frozen = FrozenEncoder.from_pretrained(self.config.encoder_path, cameras=cameras)
            self.config.encoder_config = dict(vars(frozen.config))
            encoder = frozen.module(trainable=False)
        else:  # reloaded: the architecture from the config, the weights from the policy's own checkpoint
            curl = CurlConfig(**self.config.encoder_config)
            if list(curl.cameras) != cameras:
                raise ConfigError(
                    f"the policy's encoder reads cameras {curl.cameras}, its inputs have {cameras}: give it "
                    f"inputs with those cameras (e.g. --env.cameras='[{','.join(curl.cameras)}]')"
                )
            encoder = CameraEncoder(curl).requires_grad_(False)
        if self.config.finetune_encoder:
            frozen_layers = self.config.frozen_conv_layers
            if frozen_layers > encoder.config.num_layers:
                raise ConfigError(
                    f"frozen_conv_layers={frozen_layers}, but the encoder has {encoder.config.num_layers} "
                    f"conv layers: use 0..{encoder.config.num_layers}"
                )
            if frozen_layers and (encoder.config.image_size - encoder.config.crop_size) % 2:
                raise ConfigError(
                    f"frozen_conv_layers needs an even image_size - crop_size (the stored maps are cropped "
                    f"in 2-px steps), the encoder has {encoder.config.image_size} -> {encoder.config.crop_size}"
                )
            for module in encoder.encoder.head_modules(first_layer=frozen_layers):
                module.requires_grad_(True)
        return encoder.train(self.config.finetune_encoder)

    def observation_features(
        self,
        batch: dict[str, Tensor],
        random_crop: bool = False,
        target: bool = False,
        actor_only: bool = False,
        encoder: nn.Module | None = None,
    ) -> Tensor:
        """The critics' input ``(..., obs_dim)``: encoder features then normalised states (the actor reads
        its prefix, :meth:`actor_input`). ``target``: through the target encoder (fine-tuning's TD targets;
        the encoder itself otherwise). ``actor_only``: the actor's input alone ``(..., actor_obs_dim)``, which
        needs no privileged state in ``batch`` (acting). ``encoder``: through this copy of the encoder
        instead (o2o_td3's frozen end-of-offline one)."""
        parts = []
        if self.encoder is not None:
            images = {k: batch[k] for k in self.config.camera_keys}
            if encoder is None:
                encoder = self.encoder_target if target and self.encoder_target is not None else self.encoder
            with torch.set_grad_enabled(torch.is_grad_enabled() and self.config.finetune_encoder):
                parts.append(encoder(images, random_crop=random_crop))
        keys = self.config.actor_state_keys if actor_only else self.config.state_keys
        return torch.cat([*parts, self.states(batch, keys)], dim=-1)

    def actor_input(self, features: Tensor) -> Tensor:
        """The actor's part of critic-side features (a no-op on features that are the actor's already)."""
        return features[..., : self.actor_obs_dim]

    def raw_states(self, batch: dict[str, Tensor], keys: list[str] | None = None) -> Tensor:
        """The raw low-dimensional inputs (``state_keys`` unless given) side by side ``(..., S)``: what the
        replay buffer stores."""
        keys = self.config.state_keys if keys is None else keys
        if keys:
            return torch.cat([batch[k].float() for k in keys], dim=-1)
        images = batch[self.config.camera_keys[0]]  # no state inputs: an empty (..., 0)
        return images.new_zeros(*images.shape[:-3], 0, dtype=torch.float32)

    def states(self, batch: dict[str, Tensor], keys: list[str] | None = None) -> Tensor:
        """The normalised, clipped low-dimensional inputs the networks read (:class:`StateInput`)."""
        return self.state_input(self.raw_states(batch, keys))

    # -- what lerobot-o2o-train's replay buffer stores per frame --------------------------------------
    @property
    def stores_encoder_input(self) -> bool:
        """Fine-tuning: the buffer keeps each frame's input to the layers that learn (:meth:`replay_frames`)
        and every update encodes it; otherwise it keeps features of a few crops through the frozen encoder."""
        return self.encoder is not None and self.config.finetune_encoder

    @torch.no_grad()
    def replay_frames(self, batch: dict[str, Tensor]) -> Tensor:
        """``(N, ...)`` what fine-tuning stores per frame: the frozen convs' maps over the whole image (float16)
        or, with no frozen conv, the stacked uint8 views."""
        from lerobot_o2o.encoders.views import stack_views

        curl = self.encoder.config
        stacked = stack_views({k: batch[k] for k in self.config.camera_keys}, curl.cameras, curl.image_size)
        layers = self.config.frozen_conv_layers
        return self.encoder.maps(stacked, layers).half() if layers else stacked

    def replay_features(self, frames: Tensor, raw_states: Tensor, target: bool = False) -> Tensor:
        """Stored frames (:meth:`replay_frames`) and raw states -> ``(B, obs_dim)`` features through a random
        crop and the learning layers, with gradient (or through the target encoder, without)."""
        encoder = self.encoder_target if target else self.encoder
        with torch.set_grad_enabled(torch.is_grad_enabled() and not target):
            encoded = encoder.encode_maps(frames, self.config.frozen_conv_layers, random_crop=True)
        return torch.cat([encoded, self.state_input(raw_states)], dim=-1)

    def replay_observations(self, b: Batch) -> tuple[Tensor, Tensor]:
        """A replay batch's (obs, next_obs) features. The buffer stores crop features (or, fine-tuning, the
        encoder's input frames) and the *raw* states; the states are normalised here, as when acting."""
        if b.obs_frames is None:
            return self.stored_features(b.obs), self.stored_features(b.next_obs)
        return self.replay_features(b.obs_frames, b.obs), self.replay_features(
            b.next_frames, b.next_obs, True
        )

    def frame_cache_encoder(self) -> Callable[[Tensor], Tensor] | None:
        """A fixed function of a stored encoder input that the buffer computes once per frame and returns in
        ``Batch.obs_cached`` / ``next_cached`` (``ReplayBuffer.cache_frames``); None: nothing to keep."""
        return None

    def needs_recorded_goals(self, t: int) -> bool:
        """Whether the update at schedule time ``t`` reads a hindsight batch's recorded goals too."""
        return False

    def stored_features(self, stored: Tensor) -> Tensor:
        """``(B, F + raw_dim)`` stored crop features and raw states -> ``(B, obs_dim)``."""
        split = stored.shape[-1] - self.state_input.raw_dim
        return torch.cat([stored[..., :split], self.state_input(stored[..., split:])], dim=-1)

    @torch.no_grad()
    def update_encoder_target(self) -> None:
        if self.encoder_target is not None:
            soft_update(self.encoder, self.encoder_target, self.config.encoder_tau)

    # -- acting: subclasses give act (deterministic) and explore (the behaviour policy) -----------------
    def act(self, features: Tensor) -> Tensor:
        raise NotImplementedError

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor]) -> Tensor:
        self.eval()
        self.check_observation(batch)
        return self.act(self.observation_features(batch, actor_only=True))

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor]) -> Tensor:
        return self.select_action(batch).unsqueeze(1)

    def explore(self, features: Tensor, t: int, rng: np.random.Generator) -> np.ndarray:
        """The behaviour policy's action online at training time ``t``."""
        raise NotImplementedError

    @torch.no_grad()
    def explore_batch(self, batch: dict[str, Tensor], t: int, rng: np.random.Generator) -> np.ndarray:
        """:meth:`explore` on an observation batch (what the trainer calls)."""
        return self.explore(self.observation_features(batch), t, rng)

    def schedule_values(self, t: int) -> dict[str, float | str]:
        """What the eval log records about the training schedule at ``t``."""
        raise NotImplementedError

    def reset(self) -> None:
        pass  # no action queue or recurrent state

    def get_optim_params(self) -> list[nn.Parameter]:
        return [p for p in self.parameters() if p.requires_grad]  # targets (and a frozen encoder) excluded

    # -- pieces of the TD losses both policies share ------------------------------------------------
    def td_target(
        self, reward: Tensor, terminal: Tensor, next_value: Tensor, discount: Tensor | None = None
    ) -> Tensor:
        """``r + gamma * (1 - terminal) * V(s')``, clipped to the reward's range when configured.

        ``discount`` (B,) replaces gamma per sample for n-step targets (gamma^k)."""
        cfg = self.config
        gamma = cfg.discount if discount is None else discount
        y = reward + gamma * (1.0 - terminal.float()) * next_value
        if cfg.clip_td_target:
            low, high = (r / (1.0 - cfg.discount) for r in REWARD_RANGE)
            y = y.clamp(low, high)
        return y

    def critic_loss(
        self, obs: Tensor, action: Tensor, y: Tensor, valid: Tensor | None
    ) -> tuple[Tensor, Tensor]:
        """Every critic's squared TD error, summed over critics and averaged over the valid samples; also
        returns the critics' Q(s, a) ``(num_critics, B)``."""
        valid = torch.ones_like(y) if valid is None else valid.float()
        q = self.critic(obs, action)
        loss = (((q - y) ** 2).sum(0) * valid).sum() / valid.sum().clamp(min=1.0)
        return loss, q

    def lerobot_train_batch(self, batch: dict[str, Tensor]) -> Batch:
        """``lerobot-train``'s batch of (o_t, o_t+1) pairs (``observation_delta_indices``) as transitions."""
        from lerobot_o2o.policies.lerobot_train_data import FEATURES

        crop = self.encoder is not None
        keys = [*self.config.camera_keys, *self.config.state_keys]
        if FEATURES in batch:  # a frozen encoder's crops, encoded once at load (PolicyFrames)
            parts = [batch[FEATURES], *([self.states(batch)] if self.config.state_keys else [])]
            features = torch.cat(parts, dim=-1)  # (B, 2, D)
            obs, next_obs = features[:, 0], features[:, 1]
        elif self.encoder_target is None:
            features = self.observation_features(batch, random_crop=crop)  # (B, 2, D)
            obs, next_obs = features[:, 0], features[:, 1]
        else:  # fine-tuning: the next observation through the target encoder
            obs = self.observation_features({k: batch[k][:, 0] for k in keys}, random_crop=crop)
            with torch.no_grad():
                next_obs = self.observation_features({k: batch[k][:, 1] for k in keys}, crop, target=True)
        pad_key = f"{(self.config.state_keys or self.config.camera_keys)[0]}_is_pad"
        pad_key = pad_key if pad_key in batch else f"{FEATURES}_is_pad"
        return Batch(
            obs=obs,
            action=batch["action"],
            reward=batch["next.reward"].float(),
            next_obs=next_obs,
            terminal=torch.zeros_like(batch["next.reward"]),  # Fetch episodes end by time limit only
            valid=~batch[pad_key][:, 1] if pad_key in batch else None,  # the last frame has no successor
        )


def make_feature_policy_pre_post_processors(config: FeaturePolicyConfig, dataset_stats: Any = None):
    """LeRobot's default pipeline (rename, batch, device; to CPU). Its normaliser steps pass every input
    unchanged (``normalization_mapping``): the policy normalises its states itself (:class:`StateInput`)."""
    from lerobot.processor import make_default_pre_post_processors

    return make_default_pre_post_processors(config, dataset_stats, normalizer_device=config.device)
