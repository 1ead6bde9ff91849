"""The CURL model: a FERM/CURL pixel encoder, its momentum key encoder and the bilinear InfoNCE objective.

* :class:`PixelEncoder` — 3x3 convs (``num_filters`` channels, strides 2,1,1,... or 2,2,1,...) + Linear + LayerNorm, from the
  stacked views of one time step (``3V`` x crop x crop) to a ``feature_dim`` state. No tanh after the LayerNorm:
  FERM/CURL build their encoders with ``output_logits=True``.
  ``readout="spatial_softmax"`` replaces the flattened map by keypoints (:class:`SpatialSoftmax`).
* :class:`CurlModel` — query encoder (trained), key encoder (an EMA copy, no gradient), and the learned matrix W
  of the similarity ``q^T W k``. The positive of each anchor is the other crop of the same frame, the negatives
  the other frames of the batch (Laskin et al. 2020, Alg. 1).
* :class:`CameraEncoder` — a :class:`PixelEncoder` behind the camera-dict interface the rest of the project
  uses (select and stack the configured views, crop, encode); what policies fine-tune.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping

import torch
import torch.nn.functional as F
from torch import nn

from lerobot_o2o.encoders import augment
from lerobot_o2o.encoders.config import CurlConfig
from lerobot_o2o.encoders.views import stack_views


def _orthogonal_init(module: nn.Module) -> None:
    """FERM/CURL's init: orthogonal Linear weights, delta-orthogonal convs (only the kernel centre is set)."""
    if isinstance(module, nn.Linear):
        nn.init.orthogonal_(module.weight)
        nn.init.zeros_(module.bias)
    elif isinstance(module, nn.Conv2d):
        nn.init.zeros_(module.weight)
        if module.bias is not None:
            nn.init.zeros_(module.bias)
        mid = module.weight.shape[2] // 2
        nn.init.orthogonal_(module.weight[:, :, mid, mid], nn.init.calculate_gain("relu"))


def drop_keypoint_bias(state_dict: dict, prefix: str = "") -> None:
    """Encoders saved before the keypoints' 1x1 conv lost its bias load unchanged: it never moved an output.
    ``prefix``: where the :class:`SpatialSoftmax` sits in ``state_dict`` (``"spatial_softmax."`` in a
    :class:`PixelEncoder`'s)."""
    state_dict.pop(prefix + "keypoints.bias", None)


def _drop_keypoint_bias_hook(module, state_dict, prefix, *args) -> None:
    drop_keypoint_bias(state_dict, prefix)


class SpatialSoftmax(nn.Module):
    """``(B, C, H, W)`` -> ``(B, 2K)``: a 1x1 conv to K maps, a softmax over each map's pixels, its expected
    (x, y) in [-1, 1]. A learned temperature sharpens or widens the softmax; coordinates move linearly with
    what each map tracks, so a Linear layer after it can read positions and their differences."""

    def __init__(self, channels: int, side: int, num_keypoints: int):
        super().__init__()
        # no bias: it would shift every pixel of a map equally, which the softmax ignores
        self.keypoints = nn.Conv2d(channels, num_keypoints, 1, bias=False)
        self.register_load_state_dict_pre_hook(_drop_keypoint_bias_hook)
        self.log_temperature = nn.Parameter(torch.zeros(()))
        coords = torch.linspace(-1.0, 1.0, side)
        grid_y, grid_x = torch.meshgrid(coords, coords, indexing="ij")
        self.register_buffer(
            "grid", torch.stack([grid_x.flatten(), grid_y.flatten()], dim=1), persistent=False
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # softmax(W x / T) as one batched product with T folded into the 1x1 conv's (K, C) weights: dividing
        # the (B, K, H*W) maps, and that division's backward, took half the readout's time (docs/benchmarks.md)
        weight = self.keypoints.weight.flatten(1) * torch.exp(-self.log_temperature)
        maps = torch.bmm(weight.expand(x.shape[0], -1, -1), x.flatten(2))  # (B, K, H*W)
        attention = torch.softmax(maps, dim=-1)
        return (attention @ self.grid).flatten(1)  # (B, K, 2) -> (B, 2K)


class PixelEncoder(nn.Module):
    """Stacked views ``(B, 3V, S, S)`` -> ``(B, feature_dim)``.

    Input: ``uint8`` in [0, 255] or float in [0, 1] (the dtype decides, never the values).
    ``views="per_view"`` runs one shared conv trunk on each 3-channel view and concatenates the feature maps
    before the linear layer (same parameter count in the convs, ``V`` times the linear input).
    """

    def __init__(self, config: CurlConfig):
        super().__init__()
        self.per_view = config.views == "per_view"
        self.autocast_bf16 = config.autocast_bf16
        self.channels_last = config.channels_last or config.autocast_bf16
        self.num_views = len(config.cameras)
        in_channels = 3 if self.per_view else config.in_channels
        self.convs = nn.ModuleList(
            nn.Conv2d(in_channels if i == 0 else config.num_filters, config.num_filters, 3, config.stride(i))
            for i in range(config.num_layers)
        )
        side = config.map_side(config.crop_size)  # 84 -> 41 -> 39 -> 37 -> 35 (one strided layer)
        if side < 1:
            raise ValueError(
                f"crop_size={config.crop_size} is too small for {config.num_layers} conv layers: "
                "use a larger crop or fewer layers"
            )
        maps = self.num_views if self.per_view else 1
        if config.readout == "spatial_softmax":
            self.spatial_softmax: SpatialSoftmax | None = SpatialSoftmax(
                config.num_filters, side, config.num_keypoints
            )
            flat = 2 * config.num_keypoints * maps
        else:
            self.spatial_softmax = None
            flat = config.num_filters * side * side * maps
        self.fc = nn.Linear(flat, config.feature_dim)
        self.ln = nn.LayerNorm(config.feature_dim)
        self.apply(_orthogonal_init)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(x, first_layer=0)

    def trunk(self, x: torch.Tensor, layers: int | None = None) -> torch.Tensor:
        """The first ``layers`` convs (default: all): ``(B, 3V, S, S)`` -> maps ``(B, C', S', S')``, ``C'`` the
        views' channels side by side (``V * num_filters`` per view).

        No padding and stride-2 layers first, so the trunk is shift-equivariant in steps of 2 px per strided
        layer run (``config.downsampling``): with one, the maps of a crop at offset ``(2i, 2j)`` are the whole
        image's maps cropped at ``(i, j)``. RL can
        store one map per frame and crop it instead of re-running the frozen convs on every update."""
        batch, x = x.shape[0], self._conv_input(x)
        with self._autocast(x):
            for conv in self.convs[: len(self.convs) if layers is None else layers]:
                x = torch.relu(conv(x))
        return x.float().contiguous().reshape(batch, -1, *x.shape[-2:])

    def head(self, maps: torch.Tensor, first_layer: int | None = None) -> torch.Tensor:
        """The convs from ``first_layer`` on (default: none left), then the readout: ``(B, C', S', S')`` ->
        ``(B, feature_dim)``. ``head(x, first_layer=0)`` is the whole encoder."""
        batch, x = maps.shape[0], self._conv_input(maps)
        with self._autocast(x):
            for conv in self.convs[len(self.convs) if first_layer is None else first_layer :]:
                x = torch.relu(conv(x))
            if self.spatial_softmax is not None:
                x = self.spatial_softmax(x)
            x = self.fc(x.reshape(batch, -1))
        return self.ln(x.float())

    def _autocast(self, x: torch.Tensor) -> torch.autocast:
        return torch.autocast(x.device.type, dtype=torch.bfloat16, enabled=self.autocast_bf16)

    def _conv_input(self, x: torch.Tensor) -> torch.Tensor:
        """Images or maps as the convs take them: float, one view per sample with ``per_view``."""
        x = x.float().div_(255.0) if x.dtype == torch.uint8 else x.float()
        if self.per_view:
            x = x.reshape(x.shape[0] * self.num_views, -1, *x.shape[-2:])
        # oneDNN's convs skip a reorder per layer on NHWC input: a bf16 fine-tuning update of the keypoint
        # encoder (batch 128, 2 threads) went 320 -> 235 ms here; float32 only with `channels_last`.
        return x.contiguous(memory_format=torch.channels_last) if self.channels_last else x

    def head_modules(self, first_layer: int | None = None) -> list[nn.Module]:
        """What :meth:`head` runs from ``first_layer``: the convs left, the readout, Linear and LayerNorm."""
        start = len(self.convs) if first_layer is None else first_layer
        readout = [m for m in (self.spatial_softmax, self.fc, self.ln) if m is not None]
        return [*self.convs[start:], *readout]


class CurlModel(nn.Module):
    """Query/key encoders + bilinear W; see the module docstring. Built deterministically from ``config.seed``."""

    def __init__(self, config: CurlConfig):
        super().__init__()
        self.config = config
        with torch.random.fork_rng(devices=[]):  # seeded init, without touching the caller's RNG
            torch.manual_seed(config.seed)
            self.query_encoder = PixelEncoder(config)
            # CURL initialises W uniformly in [0, 1).
            self.W = nn.Parameter(torch.rand(config.feature_dim, config.feature_dim))
        self.key_encoder = copy.deepcopy(self.query_encoder).requires_grad_(False)

    def compute_logits(self, z_query: torch.Tensor, z_key: torch.Tensor) -> torch.Tensor:
        """``(B, B)`` similarities ``q_i^T W k_j``; the row max is subtracted (stable, same softmax)."""
        logits = z_query @ (self.W @ z_key.T)
        return logits - logits.max(dim=1, keepdim=True).values

    def loss(self, query_crops: torch.Tensor, key_crops: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """InfoNCE of two crops of the same B frames: (loss, contrastive accuracy).

        Accuracy is the fraction of anchors whose most similar key is their own positive (chance: 1/B).
        """
        return self.contrastive_loss(self.query_encoder(query_crops), key_crops)

    def contrastive_loss(
        self, z_query: torch.Tensor, key_crops: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`loss` from query features already computed (an auxiliary loss can share them)."""
        with torch.no_grad():
            z_key = self.key_encoder(key_crops)
        logits = self.compute_logits(z_query, z_key)
        labels = torch.arange(logits.shape[0], device=logits.device)
        accuracy = (logits.detach().argmax(dim=1) == labels).float().mean()
        return F.cross_entropy(logits, labels), accuracy

    @torch.no_grad()
    def update_key_encoder(self, tau: float | None = None) -> None:
        """Momentum update, parameter-wise: ``k <- (1 - tau) k + tau q`` (``tau`` default: the config's)."""
        tau = self.config.key_encoder_tau if tau is None else tau
        keys = list(self.key_encoder.parameters())
        queries = list(self.query_encoder.parameters())
        torch._foreach_mul_(keys, 1.0 - tau)
        torch._foreach_add_(keys, queries, alpha=tau)

    def optim_params(self) -> list[nn.Parameter]:
        """What the contrastive loss trains: the query encoder and W (the key encoder only follows by EMA)."""
        return [*self.query_encoder.parameters(), self.W]


class CameraEncoder(nn.Module):
    """``{camera: image}`` -> ``(..., feature_dim)`` with a :class:`PixelEncoder`; trainable like any module.

    Images: ``uint8`` (or float in [0, 1]) shaped ``(..., H, W, 3)`` or ``(..., 3, H, W)``, H = W =
    ``config.image_size``; cameras the encoder was not trained on are ignored. The configured views are
    stacked, then centre-cropped (default) or randomly cropped (``random_crop=True``, an independent crop
    per sample, the augmentation RL uses) to ``config.crop_size``.
    """

    def __init__(self, config: CurlConfig, encoder: PixelEncoder | None = None):
        super().__init__()
        self.config = config
        self.encoder = encoder if encoder is not None else PixelEncoder(config)

    @property
    def feature_dim(self) -> int:
        return self.config.feature_dim

    def forward(
        self,
        images: Mapping[str, torch.Tensor],
        random_crop: bool = False,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        stacked = stack_views(images, self.config.cameras, self.config.image_size).to(self._device)
        return self.encode_stacked(stacked, random_crop=random_crop, generator=generator)

    def encode_stacked(
        self, stacked: torch.Tensor, random_crop: bool = False, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """Like :meth:`forward`, from views already stacked by :func:`stack_views`: ``(..., 3V, H, W)``."""
        lead = stacked.shape[:-3]
        flat = stacked.reshape(-1, *stacked.shape[-3:])
        size = self.config.crop_size
        if random_crop:
            crops = augment.random_crop(flat, size, generator, self.config.max_shift)
        else:
            crops = augment.center_crop(flat, size)
        return self.encoder(crops).reshape(*lead, self.config.feature_dim)

    # -- frames stored once, cropped per sample (fine-tuning through the critic, rl/buffer.py) ------------
    def maps(self, stacked: torch.Tensor, layers: int) -> torch.Tensor:
        """Whole, uncropped stacked views ``(..., 3V, H, W)`` through the first ``layers`` convs (the frozen ones
        when fine-tuning the rest): ``(..., C', M, M)`` maps, or the uint8 views themselves for ``layers=0``.

        A crop of these (:meth:`encode_maps`) gives exactly the maps of the image crop at twice the offset
        (:meth:`PixelEncoder.trunk`), so frozen convs run once per frame instead of once per update."""
        if layers == 0:
            return stacked
        lead = stacked.shape[:-3]
        maps = self.encoder.trunk(stacked.reshape(-1, *stacked.shape[-3:]).to(self._device), layers)
        return maps.reshape(*lead, *maps.shape[-3:])

    def encode_maps(
        self,
        maps: torch.Tensor,
        layers: int,
        random_crop: bool = False,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """:meth:`maps` output -> features: a crop of the maps, the convs after ``layers``, the readout. The
        centre crop equals :meth:`forward`'s; a random crop is an image crop at an offset that is a multiple
        of ``config.downsampling(layers)`` (``max_shift`` divided by it) once ``layers >= 1``."""
        lead = maps.shape[:-3]
        flat = maps.reshape(-1, *maps.shape[-3:]).to(self._device)
        step = self.config.downsampling(layers)
        margin = (self.config.image_size - self.config.crop_size) // step
        size, shift = flat.shape[-1] - margin, self.config.max_shift
        if shift is not None:
            shift //= step
        flat = (
            augment.random_crop(flat, size, generator, shift)
            if random_crop
            else augment.center_crop(flat, size)
        )
        return self.encoder.head(flat, first_layer=layers).reshape(*lead, self.config.feature_dim)

    @property
    def _device(self) -> torch.device:
        return next(self.encoder.parameters()).device
