"""CURL pretraining on in-memory frames, and the output folder it writes.

One update (Laskin et al. 2020, Alg. 1; FERM's ``--warmup_cpc``): draw ``batch_size`` distinct frames, take two
independent random crops of each (query and key), InfoNCE over the batch with the bilinear similarity, one
Adam step on the query encoder and W, then the key encoder's EMA step. Deterministic for a given seed, device
and thread count (a ``torch.Generator`` drives the sampling and the crops; the weights are seeded).

FERM steps the encoder with two Adam optimizers on the same gradient (``encoder_optimizer`` and
``cpc_optimizer``); here one Adam holds the query encoder and W, which is what that pair amounts to up to the
doubled step on the encoder.

Measured on 2 CPU cores (torch 2.11, 2 threads), one default update (batch 128, three stacked views): crops
7 ms, query + key forward 180-230 ms, backward 200-300 ms, Adam (fused) + EMA 9 ms: ~0.45-0.55 s alone on the
machine, 1.2-1.8 s while other jobs share the cores.
"""

from __future__ import annotations

import json
import logging
import math
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from lerobot_o2o.encoders.augment import random_crop
from lerobot_o2o.encoders.checkpoint import save_encoder
from lerobot_o2o.encoders.config import CurlConfig
from lerobot_o2o.encoders.model import CurlModel
from lerobot_o2o.encoders.scene import MIN_EPISODES, scene_blocks
from lerobot_o2o.errors import ConfigError, OutputExistsError
from lerobot_o2o.utils.io import partial_path, replace_dir

log = logging.getLogger(__name__)

TRAIN_CONFIG_NAME = "train_config.json"
METRICS_NAME = "metrics.json"
PROVENANCE_NAME = "provenance.json"
CARD_NAME = "README.md"


@dataclass
class PretrainResult:
    model: CurlModel
    config: CurlConfig
    history: list[dict[str, float]] = field(default_factory=list)  # one row per log window
    seconds: float = 0.0  # wall time of the updates (data loading excluded)
    num_frames: int = 0

    @property
    def final(self) -> dict[str, float]:
        """Loss / accuracy averaged over the last log window (NaN before any update)."""
        return self.history[-1] if self.history else {"loss": math.nan, "accuracy": math.nan}

    def final_or_none(self, name: str) -> float | None:
        """``final[name]``, None (JSON null) when no update ran."""
        return self.final[name] if self.history else None

    @property
    def frames_per_second(self) -> float:
        """Frames (each: all views, two crops) through one update, per second."""
        updates = self.history[-1]["update"] if self.history else 0
        return updates * self.config.batch_size / self.seconds if updates else 0.0


def resolve_device(device: str) -> torch.device:
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


def pretrain(
    config: CurlConfig,
    frames: torch.Tensor,
    *,
    log_every: int = 100,
    device: str = "cpu",
    progress: bool = True,
    on_log: Callable[[int, CurlModel], None] | None = None,
    actions: torch.Tensor | None = None,
    environment_state: torch.Tensor | None = None,
    hindsight_goal: torch.Tensor | None = None,
    hindsight_block: torch.Tensor | None = None,
    episode_index: np.ndarray | None = None,
) -> PretrainResult:
    """Train a :class:`CurlModel` on ``frames`` = uint8 ``(N, 3V, image_size, image_size)`` (stacked views).

    ``actions`` ``(N, A)``: each frame's recorded action, for the auxiliary head of ``config.action_weight``;
    ``environment_state`` ``(N, S)``: each frame's simulator state, for ``config.environment_state_weight``;
    ``hindsight_goal`` / ``hindsight_block`` ``(N, D)``: each frame's hindsight goal / block (encoders/
    hindsight.py; NaN rows: no label), for ``config.hindsight_goal_weight`` / ``hindsight_block_weight`` (each
    required when its weight is > 0, unused otherwise); ``episode_index`` ``(N,)``: each frame's episode, for
    ``config.scene_block_weight`` (encoders/scene.py finds the block in each episode's global view).

    ``on_log(update, model)`` is called after each log (e.g. to probe the encoder along the way); the model is
    in train mode and must be left unchanged.
    """
    from tqdm.contrib.logging import logging_redirect_tqdm

    from lerobot_o2o.utils.progress import progress as progress_bar

    expected = (config.in_channels, config.image_size, config.image_size)
    if frames.dim() != 4 or tuple(frames.shape[1:]) != expected:
        raise ValueError(
            f"expected stacked frames shaped (N, {', '.join(map(str, expected))}) for cameras {config.cameras}, "
            f"found {tuple(frames.shape)}"
        )
    if frames.dtype != torch.uint8:
        raise ValueError(f"expected uint8 frames, found {frames.dtype}")
    num_frames = frames.shape[0]
    if num_frames < config.batch_size:
        raise ConfigError(
            f"the dataset has {num_frames} frames, fewer than batch_size={config.batch_size}: every frame of a "
            "batch must be distinct (the others are its negatives); lower --curl.batch_size"
        )
    dev = resolve_device(device)
    frames = frames.to(dev)
    model = CurlModel(config).to(dev)
    model.train()
    given = {
        "action": actions,
        "environment_state": environment_state,
        "reconstruction": global_view_targets(frames, config) if config.reconstruction_weight else None,
        "hindsight_goal": hindsight_goal,
        "hindsight_block": hindsight_block,
        "scene_block": scene_block_targets(frames, episode_index, config)
        if config.scene_block_weight
        else None,
    }
    auxiliaries = [
        aux
        for name in _AUXILIARY_TARGETS
        if (aux := _auxiliary(name, given[name], num_frames, config)) is not None
    ]
    params = model.optim_params()
    for aux in auxiliaries:
        aux.to(dev)
        params += list(aux.head.parameters())
    optimizer = torch.optim.Adam(params, lr=config.lr, fused=dev.type in ("cpu", "cuda"))
    generator = torch.Generator(device=dev).manual_seed(config.seed)

    result = PretrainResult(model, config, num_frames=num_frames)
    window_loss, window_acc, window_n = 0.0, 0.0, 0
    window_aux = dict.fromkeys((aux.metric for aux in auxiliaries), 0.0)
    start = time.perf_counter()
    bar = progress_bar(range(1, config.updates + 1), desc="curl pretrain", unit="upd", disable=not progress)
    with logging_redirect_tqdm():
        for update in bar:
            index = torch.randperm(num_frames, generator=generator, device=dev)[: config.batch_size]
            batch = frames[index]
            query = random_crop(batch, config.crop_size, generator, config.max_shift)
            key = random_crop(batch, config.crop_size, generator, config.max_shift)
            z_query = model.query_encoder(query)
            loss, accuracy = model.contrastive_loss(z_query, key)
            for aux in auxiliaries:  # config.<name>_weight of each name in _AUXILIARY_TARGETS
                mse = aux.loss(z_query, index)
                window_aux[aux.metric] += mse.item()
                loss = loss + aux.weight * mse
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            model.update_key_encoder()

            window_loss += loss.item()
            window_acc += accuracy.item()
            window_n += 1
            if update % log_every == 0 or update == config.updates:
                row = {
                    "update": update,
                    "loss": window_loss / window_n,
                    "accuracy": window_acc / window_n,
                    "seconds": time.perf_counter() - start,
                }
                row.update({metric: total / window_n for metric, total in window_aux.items()})
                result.history.append(row)
                bar.set_postfix(loss=f"{row['loss']:.3f}", acc=f"{row['accuracy']:.2f}")
                log.info(
                    "update %d/%d: loss %.4f, contrastive accuracy %.3f (chance %.3f)%s, %.2f s/update",
                    update,
                    config.updates,
                    row["loss"],
                    row["accuracy"],
                    1 / config.batch_size,
                    "".join(f", {metric} {row[metric]:.4f}" for metric in window_aux),
                    row["seconds"] / update,
                )
                window_loss, window_acc, window_n = 0.0, 0.0, 0
                window_aux = dict.fromkeys(window_aux, 0.0)
                if on_log is not None:
                    on_log(update, model)
    result.seconds = time.perf_counter() - start
    model.eval()
    return result


@dataclass
class _Auxiliary:
    """A linear head on the query features regressing one per-frame target beside InfoNCE (MSE, weighted)."""

    metric: str  # the history column of its MSE, e.g. "action_mse"
    weight: float
    head: nn.Linear
    targets: torch.Tensor  # (N, D) float32, standardised when asked; 0 where unlabelled
    labelled: torch.Tensor | None = None  # (N,) bool: the frames that have a target; None: all of them

    def to(self, device: torch.device) -> None:
        self.head = self.head.to(device)
        self.targets = self.targets.to(device)
        if self.labelled is not None:
            self.labelled = self.labelled.to(device)

    def loss(self, features: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
        """The MSE of the head on the batch ``features`` of frames ``index``, over its labelled frames only."""
        if self.labelled is None:
            return F.mse_loss(self.head(features), self.targets[index])
        squared = (self.head(features) - self.targets[index]).pow(2).mean(1)
        weight = self.labelled[index].float()
        return (squared * weight).sum() / weight.sum().clamp_min(1.0)  # 0 in a batch without a label


# Each auxiliary's name (its weight is ``config.<name>_weight``) -> (the dataset column it regresses, whether
# its targets are z-scored). Standardised: positions in metres would otherwise weigh ~100x less than InfoNCE.
_AUXILIARY_TARGETS = {
    "action": ("action", False),
    "environment_state": ("observation.environment_state", True),
    "reconstruction": ("the global view", True),
    "hindsight_goal": ("observation.state' and 'next.reward", True),
    "hindsight_block": ("observation.state' and 'action", True),
    "scene_block": ("episode_index", True),
}


# Why a hindsight auxiliary can find no label at all.
_NO_LABEL = {
    "hindsight_goal": "no episode succeeds",
    "hindsight_block": "no episode grasps the block",
    "scene_block": "no episode starts with the block in the global view",
}


def global_view_targets(frames: torch.Tensor, config: CurlConfig) -> torch.Tensor:
    """``config.reconstruction_weight``'s targets: each frame's global view, 2x2 average-pooled (100 -> 50 px),
    flattened to ``(N, 3 * (S/2)^2)`` floats in [0, 1] (the auxiliary z-scores them per pixel). The whole
    view, not the crop: the target is the same for both crops of a frame, as InfoNCE wants."""
    start = 3 * config.cameras.index("global")
    pooled = [
        F.avg_pool2d(chunk[:, start : start + 3].float().div_(255.0), 2).flatten(1)
        for chunk in frames.split(512)  # bounded peak memory on large datasets
    ]
    return torch.cat(pooled)


def scene_block_targets(
    frames: torch.Tensor, episode_index: np.ndarray | None, config: CurlConfig
) -> torch.Tensor | None:
    """``config.scene_block_weight``'s targets: where the block rests in each frame's global view
    (encoders/scene.py), NaN rows where it is not seen resting; None without ``episode_index``."""
    if episode_index is None:
        return None
    episodes = len(np.unique(episode_index))
    if episodes < MIN_EPISODES:
        raise ConfigError(
            f"scene_block_weight={config.scene_block_weight} finds the block against the median of the episodes' "
            f"first global views, and the dataset has {episodes} episodes: use one with >= {MIN_EPISODES}, or "
            "--curl.scene_block_weight=0"
        )
    start = 3 * config.cameras.index("global")
    view = frames[:, start : start + 3].cpu().numpy()
    return torch.from_numpy(scene_blocks(view, np.asarray(episode_index)))


def _auxiliary(
    name: str, targets: torch.Tensor | None, num_frames: int, config: CurlConfig
) -> _Auxiliary | None:
    """The auxiliary head of ``config.<name>_weight`` (seeded like the encoder), or None when its weight is 0.

    Standardised targets are each column's z-score, the std floored at 1e-2 (1 cm for positions, 1% of a
    pixel's range), so a constant column, e.g. Reach's absent block or the static table, is a zero target
    rather than noise blown up. Rows of NaN are unlabelled frames: the statistics and the loss skip them.
    """
    weight = getattr(config, f"{name}_weight")
    column, standardise = _AUXILIARY_TARGETS[name]
    if weight == 0:
        return None
    if targets is None:
        raise ConfigError(
            f"{name}_weight={weight} needs each frame's {name}, and none was given: use a dataset with an "
            f"'{column}' column, or --curl.{name}_weight=0 for plain CURL"
        )
    targets = torch.as_tensor(targets, dtype=torch.float32)
    if targets.ndim != 2 or targets.shape[0] != num_frames:
        raise ValueError(
            f"expected {name} shaped ({num_frames}, D), one per frame, found {tuple(targets.shape)}"
        )
    labelled = None
    if targets.isnan().any():
        labelled = ~targets.isnan().any(1)
        if not labelled.any():
            raise ConfigError(
                f"{name}_weight={weight}: no frame of the dataset has a {name} label ({_NO_LABEL[name]}): "
                f"record episodes that do, or use --curl.{name}_weight=0"
            )
    rows = targets if labelled is None else targets[labelled]
    if standardise:
        targets = (targets - rows.mean(0)) / rows.std(0).clamp_min(1e-2)
    if labelled is not None:
        targets = torch.where(labelled[:, None], targets, 0.0)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.seed + 1)
        head = nn.Linear(config.feature_dim, targets.shape[1])
    return _Auxiliary(f"{name}_mse", weight, head, targets, labelled)


def write_output(
    result: PretrainResult,
    output_dir: str | Path,
    *,
    train_config: dict[str, Any] | None = None,
    data: dict[str, Any] | None = None,
    overwrite: bool = False,
) -> Path:
    """Write the encoder folder atomically: built in a hidden sibling, renamed into place when complete.

    Contents: ``model.safetensors`` + ``config.json`` (the encoder), ``README.md`` (card), ``metrics.json``
    (the loss / accuracy log), ``train_config.json`` (the full resolved run config, when given),
    ``provenance.json`` (the package version, git commit and library versions that made it).
    """
    from lerobot_o2o.utils.provenance import provenance

    output_dir = Path(output_dir)
    check_output_dir(output_dir, overwrite)
    partial = partial_path(output_dir)
    shutil.rmtree(partial, ignore_errors=True)
    output_dir.parent.mkdir(parents=True, exist_ok=True)
    try:
        save_encoder(result.model.query_encoder, result.config, partial)
        metrics = {
            "updates": result.config.updates,
            "final_loss": result.final_or_none("loss"),
            "final_accuracy": result.final_or_none("accuracy"),
            "seconds": round(result.seconds, 2),
            "frames_per_second": result.frames_per_second,
            "num_frames": result.num_frames,
            "torch_threads": torch.get_num_threads(),
            "history": result.history,
            "data": data or {},
        }
        (partial / METRICS_NAME).write_text(json.dumps(metrics, indent=2) + "\n")
        if train_config is not None:
            (partial / TRAIN_CONFIG_NAME).write_text(json.dumps(train_config, indent=2) + "\n")
        (partial / PROVENANCE_NAME).write_text(json.dumps(provenance(), indent=2) + "\n")
        (partial / CARD_NAME).write_text(model_card(result, data or {}))
        replace_dir(partial, output_dir)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    return output_dir


def check_output_dir(output_dir: Path, overwrite: bool) -> None:
    if output_dir.exists() and not overwrite:
        raise OutputExistsError(
            f"output folder {output_dir} already exists: pass --overwrite=true to replace it, "
            "or choose another --output_dir"
        )


def model_card(result: PretrainResult, data: dict[str, Any]) -> str:
    cfg = result.config
    final = result.final
    auxiliary = ""
    if "action_mse" in final:
        auxiliary += (
            f"- auxiliary: a linear head predicted each frame's recorded action (MSE, weight "
            f"{cfg.action_weight}; final MSE {final['action_mse']:.4f})\n"
        )
    if "reconstruction_mse" in final:
        auxiliary += (
            "- auxiliary, label-free: a linear head reconstructed each frame's global view at half resolution "
            f"(each pixel z-scored; MSE, weight {cfg.reconstruction_weight}; final MSE "
            f"{final['reconstruction_mse']:.4f})\n"
        )
    if "hindsight_goal_mse" in final:
        auxiliary += (
            "- auxiliary, label-free: a linear head predicted each frame's hindsight goal, the gripper's mean "
            "position at its episode's successes (from observation.state and next.reward), and that goal minus "
            f"the gripper (standardised; MSE, weight {cfg.hindsight_goal_weight}; final MSE "
            f"{final['hindsight_goal_mse']:.4f})\n"
        )
    if "hindsight_block_mse" in final:
        auxiliary += (
            "- auxiliary, label-free: a linear head predicted where the gripper's grasp puts the block at each "
            "frame (from observation.state and action), and that minus the gripper (standardised; MSE, weight "
            f"{cfg.hindsight_block_weight}; final MSE {final['hindsight_block_mse']:.4f})\n"
        )
    if "scene_block_mse" in final:
        auxiliary += (
            "- auxiliary, label-free: a linear head predicted where the block rests in the global view, its "
            "episode's first frame minus the median first frame, on the frames before the gripper reaches it "
            f"(standardised; MSE, weight {cfg.scene_block_weight}; final MSE {final['scene_block_mse']:.4f})\n"
        )
    if "environment_state_mse" in final:
        auxiliary += (
            "- auxiliary, **sim only**: a linear head predicted each frame's simulator state "
            f"(observation.environment_state, standardised; MSE, weight {cfg.environment_state_weight}; final "
            f"MSE {final['environment_state_mse']:.4f}), labels the simulator gives and a real robot does not\n"
        )
    readout = f"{cfg.num_keypoints} spatial-softmax keypoints, " if cfg.readout == "spatial_softmax" else ""
    tags = "\n".join(f"- {t}" for t in ["lerobot-o2o", "curl", "contrastive", "fetch", "robotics"])
    return (
        f"---\nlicense: apache-2.0\nlibrary_name: lerobot-o2o\ntags:\n{tags}\n---\n\n"
        "# CURL encoder (lerobot-o2o)\n\n"
        f"A FERM/CURL pixel encoder ({cfg.num_layers} conv layers 3x3x{cfg.num_filters}, the first "
        f"{cfg.strided_layers} of stride 2, "
        f"{readout}Linear + LayerNorm) mapping the views {', '.join(cfg.cameras)} ({cfg.views} into one CNN, "
        f"{cfg.crop_size}x{cfg.crop_size} crops of {cfg.image_size}x{cfg.image_size} images) to a "
        f"{cfg.feature_dim}-d state, pretrained with CURL's contrastive objective.\n\n"
        f"- data: {data.get('source', '?')}: {data.get('episodes', '?')} episodes, {result.num_frames} frames\n"
        f"- training: {cfg.updates} updates, batch {cfg.batch_size}, Adam lr {cfg.lr}, key-encoder EMA "
        f"tau {cfg.key_encoder_tau}, seed {cfg.seed}\n"
        f"- final loss {final['loss']:.4f}, contrastive accuracy {final['accuracy']:.3f} "
        f"(chance {1 / cfg.batch_size:.3f}; mean over the last log window)\n"
        f"{auxiliary}"
        f"- time: {result.seconds:.0f} s on {torch.get_num_threads()} torch threads "
        f"({result.frames_per_second:.0f} frames/s)\n\n"
        "## Use\n\n```python\nfrom lerobot_o2o.encoders import FrozenEncoder\n\n"
        'encoder = FrozenEncoder.from_pretrained("<this folder or repo id>")\n'
        'state = encoder.encode(obs["pixels"])  # {camera: uint8 (H, W, 3)} -> float32 (feature_dim,)\n```\n'
    )
