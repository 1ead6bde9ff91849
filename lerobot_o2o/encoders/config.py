"""`CurlConfig`: everything that defines a CURL encoder and how it is pretrained.

Defaults are the FERM/CURL reference values (PAPER.md), except ``feature_dim`` = 256 (the paper's state size;
FERM uses 50). The config is saved as the checkpoint's ``config.json``, so a loaded encoder knows its cameras,
its input size and its architecture.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from lerobot_o2o.envs import CAMERA_NAMES, check_cameras

VIEW_COMBINATIONS = ("stacked", "per_view")
READOUTS = ("flatten", "spatial_softmax")
MIN_CROP_SIZE = 16  # the smallest crop the 4-layer CNN takes


@dataclass
class CurlConfig:
    # -- input -------------------------------------------------------------------------------------
    # Views fed to the encoder, in this order (their channels are stacked in this order).
    # ["global", "wrist"] is the no-GSI ablation (no goal-aware camera).
    cameras: list[str] = field(default_factory=lambda: list(CAMERA_NAMES))
    image_size: int = 100  # square size of the images the encoder is given (the rendered / recorded size)
    # The camera rig (envs/cameras.py RIGS) of the frames it was pretrained on: lerobot-o2o-pretrain sets it
    # from the dataset's recording note; a policy on this encoder acts in an env with that rig. None: unknown.
    camera_rig: str | None = None
    crop_size: int = 84  # square crop fed to the CNN: random during pretraining, centred at inference
    # Random crops (pretraining and RL's augmentation) stay within this many pixels of the centred crop on
    # each axis; None: anywhere in the image (CURL/FERM: up to +-8 px for 100 -> 84). A crop-invariant
    # encoder cannot tell a gripper moved by a few pixels from a shifted crop; see docs/experiments.md, "What do the frozen CURL features hold?".
    max_shift: int | None = None
    # -- architecture (FERM/CURL PixelEncoder) --------------------------------------------------------
    # "stacked": the views' RGB channels are stacked into one 3V-channel image, one CNN (FERM; 2.5 ms per
    # frame, 0.45 s per batch-128 update on 2 CPU cores). "per_view": one shared CNN trunk per view, outputs
    # concatenated before the linear layer (2.7x the forward cost, 4.3x the update cost: see CALIBRATION.md).
    views: str = "stacked"
    feature_dim: int = 256  # size of the encoded state (the paper's 256; FERM's default is 50)
    num_filters: int = 32  # channels of every conv layer
    num_layers: int = 4  # 3x3 conv layers; the first `strided_layers` have stride 2, the rest stride 1
    # Deviation for CPU fine-tuning (1 = FERM/CURL): the first this many convs have stride 2. A second strided
    # layer shrinks the later maps 4x (84 -> 41 -> 20 -> 18 -> 16 instead of ... 39 -> 37 -> 35), and with it
    # the cost of an update that trains the encoder through the critic (benchmarks/throughput.py --part
    # finetune).
    strided_layers: int = 1
    # How the last feature map becomes the state. "flatten": FERM/CURL's Linear over the whole map.
    # "spatial_softmax": a 1x1 conv to `num_keypoints` maps, a softmax over each map's pixels and its expected
    # (x, y) (Levine et al. 2016), then the Linear + LayerNorm: positions stay linear in the features, which the
    # flattened readout's contrastive training loses (docs/experiments.md, "What do the frozen CURL features hold?").
    readout: str = "flatten"
    num_keypoints: int = 64  # spatial_softmax only: keypoints, each giving 2 coordinates to the Linear layer
    # Run the network under bfloat16 autocast (weights stay float32; LayerNorm and the output are float32):
    # ~3-4x faster conv forward + backward on CPUs with AVX512-BF16 or AMX (this project's machine), slower
    # on CPUs without them; features within ~1% of float32. Saved with the encoder, so pretraining, RL and
    # evaluation of one encoder use the same precision. False: float32 throughout (every result so far).
    autocast_bf16: bool = False
    # Run the convs on channels-last (NHWC) input in float32 too (bf16 always does): the same values; on this
    # AMD CPU (2 threads, batch 128) a fine-tuning update with 100 px frames, 2 strided layers and 16 filters
    # took 147 ms instead of 197, at 64 px 69 instead of 61 (benchmarks/throughput.py --part finetune).
    # False: the layout of every result so far.
    channels_last: bool = False
    # -- contrastive pretraining ----------------------------------------------------------------------
    # Key-encoder EMA rate per update: k <- (1 - tau) k + tau q. FERM's encoder_tau (0.05, with
    # --warmup_cpc_ema) for its 1600 CURL warm-up updates; CURL's SAC runs use 0.05 every 2nd step.
    key_encoder_tau: float = 0.05
    lr: float = 1e-3  # Adam learning rate for the query encoder and W (FERM/CURL encoder_lr)
    batch_size: int = 128  # frames per update; the other B-1 frames of the batch are each anchor's negatives
    updates: int = 1600  # contrastive updates (FERM's --warmup_cpc 1600)
    # Weight of an auxiliary loss beside InfoNCE: a linear head predicts the dataset's action at each frame
    # from its query features (MSE). 0: plain CURL (the paper). > 0: the features must hold what the
    # demonstrator's action depends on (in Reach: the goal relative to the gripper), which CURL alone drops
    # (docs/experiments.md, "What do the frozen CURL features hold?"). Uses the demos' actions, which the offline phase clones anyway.
    action_weight: float = 0.0
    # Weight of a supervised auxiliary beside InfoNCE, **sim only**: a linear head predicts the dataset's
    # observation.environment_state (block xyz, goal xyz; each coordinate standardised) from the query features
    # (MSE). The labels come from the simulator, so this is a sim-to-real-style deviation from the paper: the
    # policy trained on such an encoder still acts from pixels and robot state alone. 0: plain CURL (the paper).
    # It asks the features for the goal, which CURL alone does not (docs/experiments.md, "A sim-supervised encoder").
    environment_state_weight: float = 0.0
    # Weight of a label-free auxiliary beside InfoNCE (a spatial autoencoder's objective, Finn et al. 2016): a
    # linear head reconstructs the global view -- the fixed camera, whose pixels map to the world -- at half
    # resolution from the query features (MSE), each pixel z-scored over the dataset. Pixels that never change
    # give zero targets, so the loss is on what moves: the gripper, the block and the goal marker, whose
    # positions CURL's crop invariance alone does not ask for. Uses the recorded frames only. 0: plain CURL.
    reconstruction_weight: float = 0.0
    # Weight of a label-free auxiliary beside InfoNCE: a linear head predicts each frame's hindsight goal, the
    # gripper's mean position over the frames at which its episode's reward said success, and that goal minus
    # the frame's gripper (encoders/hindsight.py; standardised; MSE over the frames of episodes that succeed).
    # It needs only proprioception and reward, which a robot has, and asks the features for where the goal is
    # (in the shipped demos within 0.3 cm of the true goal in Reach, 0.8 cm in PickAndPlace, 6 cm in Push,
    # where the gripper ends behind the block). 0: plain CURL.
    hindsight_goal_weight: float = 0.0
    # Weight of the same kind of label-free auxiliary for the block: the head predicts where the gripper's
    # grasp says the block is (where the close that held it was commanded, then the gripper while it holds it;
    # encoders/hindsight.py) and that minus the gripper, over the frames of episodes with a grasp (in the
    # shipped PickAndPlace demos within 0.6 cm of the true block on average). Push has no grasp. 0: off.
    hindsight_block_weight: float = 0.0
    # Weight of a label-free auxiliary for the block from the frames alone: a linear head predicts where the
    # block rests in the global view, found as the first frame of its episode minus the median first frame
    # (the robot starts every episode in one pose), on the frames before the gripper reaches it
    # (encoders/scene.py; standardised; MSE over those frames). Crops shift the block in the image, so use it
    # with max_shift 0. Needs 'global' and episodes that start with the block in view. 0: off.
    scene_block_weight: float = 0.0
    seed: int = 0  # seeds the initial weights, the batch sampling and the crops

    def __post_init__(self):
        self.cameras = list(check_cameras(self.cameras))
        if self.crop_size < MIN_CROP_SIZE:
            raise ValueError(
                f"crop_size={self.crop_size} is too small for the 4-layer CNN: use >= {MIN_CROP_SIZE} (84)"
            )
        if self.image_size < self.crop_size:
            raise ValueError(
                f"image_size={self.image_size} is smaller than crop_size={self.crop_size}: the encoder crops "
                f"{self.crop_size} px out of each image: pass a --curl.crop_size <= image_size (default 100 -> 84; "
                f"64 -> 56)"
            )
        if self.max_shift is not None and self.max_shift < 0:
            raise ValueError(f"max_shift={self.max_shift} must be >= 0, or null for CURL's unrestricted crop")
        if self.views not in VIEW_COMBINATIONS:
            raise ValueError(f"views={self.views!r}: choose one of {', '.join(VIEW_COMBINATIONS)}")
        if self.readout not in READOUTS:
            raise ValueError(f"readout={self.readout!r}: choose one of {', '.join(READOUTS)}")
        if not 1 <= self.strided_layers <= self.num_layers:
            raise ValueError(f"strided_layers={self.strided_layers}: use 1..num_layers={self.num_layers}")
        for name in ("feature_dim", "num_filters", "num_layers", "num_keypoints"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}={getattr(self, name)} must be >= 1")
        if self.batch_size < 2:
            raise ValueError(f"batch_size={self.batch_size}: InfoNCE needs >= 2 frames per batch (negatives)")
        if self.updates < 0:
            raise ValueError(f"updates={self.updates} must be >= 0")
        for name in ("reconstruction_weight", "scene_block_weight"):
            if getattr(self, name) and "global" not in self.cameras:
                raise ValueError(
                    f"{name}={getattr(self, name)} reads the global view, which cameras={self.cameras} "
                    f"lacks: add 'global' or use {name}=0"
                )
        for name in (
            "action_weight",
            "environment_state_weight",
            "reconstruction_weight",
            "hindsight_goal_weight",
            "hindsight_block_weight",
            "scene_block_weight",
        ):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}={getattr(self, name)} must be >= 0 (0: plain CURL)")
        if not 0.0 <= self.key_encoder_tau <= 1.0:
            raise ValueError(f"key_encoder_tau={self.key_encoder_tau} must be in [0, 1]")

    def stride(self, layer: int) -> int:
        """Conv ``layer``'s stride (0-based): 2 for the first ``strided_layers``, then 1."""
        return 2 if layer < self.strided_layers else 1

    def map_side(self, size: int, layers: int | None = None) -> int:
        """The side of the map the first ``layers`` convs (default: all) make of a ``size`` px image."""
        for i in range(self.num_layers if layers is None else layers):
            size = (size - 3) // self.stride(i) + 1
        return size

    def downsampling(self, layers: int) -> int:
        """How many image pixels one map pixel steps over after the first ``layers`` convs (2 per stride)."""
        return 2 ** min(layers, self.strided_layers)

    @property
    def in_channels(self) -> int:
        """Channels of the stacked input: 3 per camera."""
        return 3 * len(self.cameras)

    def to_dict(self) -> dict[str, Any]:
        return {"type": "curl", **dataclasses.asdict(self)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CurlConfig:
        data = {k: v for k, v in data.items() if k != "type"}
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown CurlConfig fields {unknown}: expected a subset of {sorted(known)}")
        return cls(**data)
