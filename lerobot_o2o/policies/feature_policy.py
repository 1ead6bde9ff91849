"""What every policy of this project shares: observations as *features* (a frozen CURL encoder's output plus
the normalised robot state, or the normalised states alone in the state-observation mode).

``FeaturePolicyConfig`` holds the observation fields and checks; ``FeaturePolicy`` builds the encoder and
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
import itertools
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from lerobot.configs import FeatureType, NormalizationMode, PreTrainedConfig
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import Tensor, nn

from lerobot_o2o.envs.state import BLOCK_COLUMNS, GOAL_COLUMNS, GRIPPER_COLUMNS
from lerobot_o2o.errors import ConfigError
from lerobot_o2o.policies.loading import check_observation, load_weights

if TYPE_CHECKING:
    from lerobot_o2o.policies.batch import Batch

STATE_KEYS = ("observation.state", "observation.environment_state")
ACHIEVED_GOALS = ("block", "gripper")


@dataclass
class FeaturePolicyConfig(PreTrainedConfig):
    # Folder (or Hub repo id) of a `lerobot-o2o-pretrain` output. None = state-observation mode: the
    # policy reads observation.state (+ observation.environment_state when present), no images.
    encoder_path: str | None = None
    # The encoder's architecture (its CurlConfig), filled in from encoder_path when the policy is first
    # built and saved with it, so a saved policy reloads without the encoder folder.
    encoder_config: dict[str, Any] | None = None
    # Fine-tune the encoder with the critic's TD loss, as FERM/CURL/DrQ do: the actor reads detached
    # features, the TD targets read an EMA copy of the encoder (encoder_tau).
    finetune_encoder: bool = False
    # Fine-tuning leaves the first this many conv layers as pretrained (0: the whole CNN learns, FERM).
    # lerobot-o2o-train's buffer stores each frame once as what those frozen layers output over the whole
    # image (the uint8 views for 0) and crops it per sample — the convs are shift-equivariant in 2-px steps,
    # so that equals encoding a random crop — and each update runs only the layers that learn. Per update
    # on 2 CPU cores (batch 256, keypoint readout): 1.0 s with all 4 frozen (only the readout learns) to
    # 3.8 s with none (benchmarks/throughput.py --part finetune): a GPU job either way.
    frozen_conv_layers: int = 0
    # EMA rate of the target encoder behind the TD targets (CURL/FERM's encoder_tau), updated with the
    # critic targets.
    encoder_tau: float = 0.05
    # Feed the robot's proprioception (observation.state) beside the encoder features in pixel mode.
    use_agent_pos: bool = True
    # Diagnostic, never a result of the method: in pixel mode also feed the true block and goal xyz
    # (observation.environment_state) beside the features. It tells what the frozen features miss (the
    # goal) from what the pixel pipeline costs (crop noise, feature scale); env obs_type
    # "pixels_agent_pos_env_state" provides it at evaluation.
    privileged_environment_state: bool = False
    # Pixel mode: also give actor and critics the goal as a vector, the goal's xyz the way a user commands
    # a task (the goal columns of observation.environment_state; the block's never reach the networks,
    # though the replay buffer keeps them for hindsight's achieved goal). False: the goal reaches the
    # policy through the cameras alone (the paper). True lets HER relabel the goal from pixels
    # (her_ratio); the views must then not show the recorded goal (no goal camera, the camera rig
    # "workspace_unmarked"), or the images contradict the relabelled goal.
    goal_vector: bool = False
    # Experimental deviation (asymmetric actor-critic, Pinto et al. 2018), pixel mode only: the critics also
    # read the true block and goal xyz (observation.environment_state) from the simulator; the actor never
    # does, so the trained policy still acts from pixels and robot state alone (lerobot-eval needs no
    # environment_state). Why: every pixel-critic run lost the offline skill within 1000 steps of f = 0, with
    # the encoder frozen or fine-tuned. With this critic on the same frozen features (o2o_privileged_critic,
    # Reach, 3 seeds) no transition evaluation fell below the end of offline, none after it reached 0%, and
    # 10k ended at 75, 55, 70% (o2o: 27) (docs/experiments.md). Training needs the simulator's state, which a real robot
    # does not give: a sim-only tool, labelled as such in every result.
    privileged_critic: bool = False
    # Deviation (found by measurement, docs/experiments.md): states are normalised with std floored at this value, in
    # the state's own units (metres, metres per step). Ten demos leave some dimensions nearly constant
    # (Reach's closed fingers: std 1e-4 and 0; their velocities 1e-4): with the raw std, physics jitter
    # online became normalised values of ~100 and wrecked the actor and critics off the demo states.
    state_std_floor: float = 0.01
    # Normalised states are clipped to [-state_clip, state_clip] (HER's clip_range idea; 0 = no clip):
    # the demo statistics cover a narrow slice of what online exploration visits.
    state_clip: float = 10.0
    # State mode: also feed the block's position relative to the gripper and the goal's relative to what
    # must reach it (goal - block; goal - gripper on Reach), in metres, normalised like the rest. The same
    # relative configuration then gives the same input anywhere on the table, which is what 10 demos need
    # to generalise from. False = the stored vectors alone (the paper's state baseline).
    relative_positions: bool = False
    # What the goal is compared with: "block" (Push, PickAndPlace) or "gripper" (Reach). The relative
    # positions and hindsight relabelling (O2OTD3Config.her_ratio) read it.
    achieved_goal: str = "block"
    # Every input passes LeRobot's preprocessor unchanged (batched, on the device): images go to the
    # encoder as they are, Fetch actions are in [-1, 1] already, and the states are normalised inside the
    # policy (StateInput, with the dataset's statistics saved in its weights) so that acting and training
    # from the replay buffer share one function.
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.IDENTITY,
            "ENV": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )

    @property
    def uses_pixels(self) -> bool:
        return self.encoder_path is not None

    # LeRobot's dataset loader gives (o_t, o_t+1) per sample: the TD target needs the next observation.
    @property
    def observation_delta_indices(self) -> list[int]:
        return [0, 1]

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_scheduler_preset(self) -> None:
        return None

    def __post_init__(self):
        if self.device in (None, "auto"):  # the best there is, without LeRobot's "not available" warning
            self.device = "cuda" if torch.cuda.is_available() else "cpu"
        super().__post_init__()
        if self.frozen_conv_layers < 0:
            raise ConfigError(f"frozen_conv_layers={self.frozen_conv_layers} must be >= 0")
        if not 0.0 <= self.encoder_tau <= 1.0:
            raise ConfigError(f"encoder_tau={self.encoder_tau} must be in [0, 1]")
        if self.privileged_critic and not self.uses_pixels:
            raise ConfigError(
                "privileged_critic is for pixel policies (the state mode's actor reads environment_state "
                "already): set encoder_path or drop privileged_critic"
            )
        if self.privileged_critic and self.privileged_environment_state:
            raise ConfigError(
                "privileged_critic and privileged_environment_state both set: the first keeps the true "
                "state from the actor, the second gives it to the actor too; choose one"
            )
        if self.goal_vector and not self.uses_pixels:
            raise ConfigError(
                "goal_vector is for pixel policies (the state mode reads the goal's xyz already): set "
                "encoder_path or drop goal_vector"
            )
        if self.goal_vector and self.reads_true_block:
            raise ConfigError(
                "goal_vector gives the policy the goal alone, privileged_environment_state and "
                "privileged_critic the block too: choose one"
            )
        if self.achieved_goal not in ACHIEVED_GOALS:
            raise ConfigError(f"achieved_goal={self.achieved_goal!r}: choose one of {list(ACHIEVED_GOALS)}")
        if self.state_std_floor < 0 or self.state_clip < 0:
            raise ConfigError(
                f"state_std_floor={self.state_std_floor}, state_clip={self.state_clip}: use values >= 0"
            )

    def validate_features(self) -> None:
        if self.action_feature is None or tuple(self.action_feature.shape) != (4,):
            found = None if self.action_feature is None else tuple(self.action_feature.shape)
            raise ConfigError(
                f"{self.type} expects a (4,) 'action' feature [dx, dy, dz, gripper], found {found}: use a Fetch "
                "dataset (lerobot-o2o-record) or env, whose actions are 4-d"
            )
        if self.uses_pixels:
            if not self.image_features:
                raise ConfigError(
                    "encoder_path is set but the inputs have no image features: pass a dataset/env with "
                    "observation.images.<camera>, or unset encoder_path for the state mode"
                )
        elif not any(k in self.input_features for k in STATE_KEYS):
            raise ConfigError(
                f"state mode needs one of {list(STATE_KEYS)} among the inputs, found {list(self.input_features)}: "
                "use a dataset/env with those, or set encoder_path for the pixel mode"
            )
        if self.relative_positions and not set(STATE_KEYS) <= set(self.state_keys):
            raise ConfigError(
                f"relative_positions needs both {list(STATE_KEYS)} among the policy's state inputs (the "
                f"state mode, or privileged state), it reads {self.state_keys}: set relative_positions=false"
            )

    @property
    def state_keys(self) -> list[str]:
        """The low-dimensional inputs the policy reads, in order."""
        keys = [k for k in STATE_KEYS if k in self.input_features]
        if self.uses_pixels:
            wanted = {
                "observation.state": self.use_agent_pos,
                "observation.environment_state": self.reads_environment_state,
            }
            return [k for k in keys if wanted[k]]
        return keys

    @property
    def reads_environment_state(self) -> bool:
        """Pixel mode: whether the policy takes observation.environment_state (its goal columns alone with
        goal_vector; the simulator's block too with the privileged fields)."""
        return self.goal_vector or self.reads_true_block

    @property
    def reads_true_block(self) -> bool:
        """Pixel mode: whether a network reads the simulator's block position (sim only: the actor with
        privileged_environment_state, the critics alone with privileged_critic)."""
        return self.privileged_environment_state or self.privileged_critic

    @property
    def actor_state_keys(self) -> list[str]:
        """The low-dimensional inputs the actor reads: ``state_keys`` less the critic's privileged state
        (last in ``STATE_KEYS``, so the actor's input is a prefix of the critic's)."""
        if self.privileged_critic:
            return [k for k in self.state_keys if k != "observation.environment_state"]
        return self.state_keys

    @property
    def camera_keys(self) -> list[str]:
        return [k for k, ft in self.input_features.items() if ft.type is FeatureType.VISUAL]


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
            low, high = (r / (1.0 - cfg.discount) for r in cfg.reward_range)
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

    def lerobot_train_batch(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """``lerobot-train``'s batch of (o_t, o_t+1) pairs (``observation_delta_indices``) as transitions."""
        crop = self.encoder is not None
        keys = [*self.config.camera_keys, *self.config.state_keys]
        if self.encoder_target is None:
            features = self.observation_features(batch, random_crop=crop)  # (B, 2, D)
            obs, next_obs = features[:, 0], features[:, 1]
        else:  # fine-tuning: the next observation through the target encoder
            obs = self.observation_features({k: batch[k][:, 0] for k in keys}, random_crop=crop)
            with torch.no_grad():
                next_obs = self.observation_features({k: batch[k][:, 1] for k in keys}, crop, target=True)
        pad_key = f"{(self.config.state_keys or self.config.camera_keys)[0]}_is_pad"
        return {
            "obs": obs,
            "action": batch["action"],
            "reward": batch["next.reward"].float(),
            "next_obs": next_obs,
            "terminal": torch.zeros_like(batch["next.reward"]),  # Fetch episodes end by time limit only
            "valid": ~batch[pad_key][:, 1] if pad_key in batch else None,  # the last frame has no successor
        }


def make_feature_policy_pre_post_processors(config: FeaturePolicyConfig, dataset_stats: Any = None):
    """LeRobot's default pipeline (rename, batch, device; to CPU). Its normaliser steps pass every input
    unchanged (``normalization_mapping``): the policy normalises its states itself (:class:`StateInput`)."""
    from lerobot.processor import make_default_pre_post_processors

    return make_default_pre_post_processors(config, dataset_stats, normalizer_device=config.device)
