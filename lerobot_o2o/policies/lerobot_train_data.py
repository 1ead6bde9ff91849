"""What ``lerobot-train`` loads for this package's policies: the columns the policy reads, decoded once.

LeRobot 0.6.1's ``make_dataset`` gives every ``observation.*`` column the policy's delta indices ([0, 1]: the
TD target's next observation), and its dataset decodes each sample's whole row: a state policy's batch of 256
pairs decoded 1,536 camera frames it never reads, and a pixel policy's decoded the same frames again at every
epoch. LeRobot has no hook for a policy to name the columns it reads, so :func:`install` (run when LeRobot
discovers the plugin) wraps ``lerobot_train``'s dataset factory: for an ``o2o_td3`` / ``ferm_sac`` policy the
training set is :class:`PolicyFrames`, LeRobot's samples (same layout, equal values) of the columns the policy
reads, held in memory after one decode, a batch made at once and loaded in the training process (``num_workers``
0); its metadata lists only those observations, so the trained policy's input features are what it reads.
Drop this once LeRobot lets a policy name its features.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import logging
import sys
from collections.abc import Mapping
from typing import Any

import torch
from torch.utils.data import Dataset
from torch.utils.data._utils.collate import collate, default_collate_fn_map

from lerobot_o2o.errors import ConfigError

DELTAS = (0, 1)  # FeaturePolicyConfig.observation_delta_indices
# LeRobot's per-frame columns beside the observations, as its items carry them
FRAME_COLUMNS = (
    "action",
    "next.reward",
    "next.done",
    "timestamp",
    "frame_index",
    "episode_index",
    "index",
    "task_index",
)
DECODE_CHUNK = 1000  # rows decoded at a time (float frames are 4x their uint8 copy)
# A frozen encoder's features of NUM_CROPS random crops per frame, made once at load (lerobot-o2o-train's
# num_crops): an item serves a random crop's features in place of the frames, which the update would
# otherwise encode at every step (256 x 2 samples x the cameras).
FEATURES = "observation.o2o_crop_features"
NUM_CROPS = 4


def read_keys(policy: Any, features: dict[str, Any]) -> list[str]:
    """The observation columns ``policy`` (a FeaturePolicyConfig) reads from a dataset with ``features``."""
    from lerobot_o2o.policies.feature_config import STATE_KEYS

    state = [k for k in STATE_KEYS if k in features]
    if not policy.uses_pixels:
        return state
    from lerobot_o2o.encoders.checkpoint import load_encoder_config

    cameras = [f"observation.images.{c}" for c in load_encoder_config(policy.encoder_path).cameras]
    missing = [k for k in cameras if k not in features]
    if missing:
        have = [k for k in features if k.startswith("observation.images.")]
        raise ConfigError(
            f"the encoder at {policy.encoder_path} reads {missing}, which the dataset lacks (it has {have}): "
            "use a dataset recorded with those cameras, or an encoder pretrained on the dataset's"
        )
    wanted = {
        "observation.state": policy.use_agent_pos,
        "observation.environment_state": policy.reads_environment_state,
    }
    return [*cameras, *(k for k in state if wanted[k])]


class PolicyFrames(Dataset):
    """A LeRobotDataset's samples of ``keys`` (each as the (o_t, o_t+1) pair with its ``_is_pad``) and the
    frame columns, decoded once into memory (frames as uint8, returned as LeRobot's float32 in [0, 1]).
    ``encoder``: a frozen :class:`~lerobot_o2o.encoders.features.FrozenEncoder`, whose cameras are served as
    :data:`FEATURES` (a random one of each frame's NUM_CROPS crops, encoded here once) instead of frames."""

    def __init__(self, dataset: Any, keys: list[str], encoder: Any = None, seed: int = 0):
        self.keys = list(keys)
        meta = copy.copy(dataset.meta)
        features = {
            k: ft for k, ft in meta.features.items() if not k.startswith("observation.") or k in self.keys
        }
        meta.info = dataclasses.replace(meta.info, features=features)
        meta.stats = {k: v for k, v in (meta.stats or {}).items() if k in features} or meta.stats
        self.meta = meta
        self.episodes = dataset.episodes
        self.absolute_to_relative_idx = dataset.absolute_to_relative_idx
        self.num_frames, self.num_episodes = dataset.num_frames, dataset.num_episodes
        self.images = {k for k in self.keys if features[k]["dtype"] in ("image", "video")}
        self.columns = _decode(
            dataset, [*self.keys, *(k for k in FRAME_COLUMNS if k in features)], self.images
        )
        self.next_row, next_is_pad = self._successors(dataset)
        self.is_pad = torch.stack([torch.zeros_like(next_is_pad), next_is_pad], 1)
        # the states' (o_t, o_t+1) pairs made once: an item is then a few row reads (frames stay single)
        self.pairs = {
            k: torch.stack([self.columns[k], self.columns[k][self.next_row]], 1)
            for k in self.keys
            if k not in self.images
        }
        self.tasks = [meta.tasks.iloc[int(i)].name for i in self.columns["task_index"]]
        self.features = None
        if encoder is not None:
            cameras = [f"observation.images.{c}" for c in encoder.cameras]
            frames = {k: self.columns.pop(k) for k in cameras}
            self.keys = [k for k in self.keys if k not in cameras]
            self.features = crop_features(encoder, frames, torch.Generator().manual_seed(seed))

    def _successors(self, dataset) -> tuple[torch.Tensor, torch.Tensor]:
        # LeRobot's query: the frame one step on, clamped to its episode (and padded there)
        ends = torch.as_tensor(dataset.meta.episodes["dataset_to_index"])[self.columns["episode_index"]]
        index = self.columns["index"]
        pad = index + 1 >= ends
        absolute = torch.where(pad, ends - 1, index + 1)
        if self.absolute_to_relative_idx is None:
            return absolute, pad
        return torch.as_tensor([self.absolute_to_relative_idx[int(a)] for a in absolute]), pad

    def __len__(self) -> int:
        return len(self.columns["index"])

    def __getitem__(self, idx: int) -> dict[str, Any]:
        return dict(self.__getitems__([idx])[0])

    def __getitems__(self, indices: list[int]) -> list[Row]:
        """The samples at ``indices``, made as one batch (a few tensor reads, not a few per sample): the loader's
        collate gets them as rows of that batch, which ``default_collate`` returns without restacking."""
        idx = torch.as_tensor(indices, dtype=torch.long)
        successor = self.next_row[idx]
        batch: dict[str, Any] = {k: self.columns[k][idx] for k in FRAME_COLUMNS if k in self.columns}
        for key in self.keys:
            if key in self.images:  # ToTensor's x / 255 of the stored uint8 frames
                rows = torch.stack([self.columns[key][idx], self.columns[key][successor]], 1)
                batch[key] = rows.float().div(255)
            else:
                batch[key] = self.pairs[key][idx]
            batch[f"{key}_is_pad"] = self.is_pad[idx]
        if self.features is not None:  # o_t's and o_t+1's crops drawn independently, as fresh crops would be
            crop = torch.randint(NUM_CROPS, (len(idx), 2))
            batch[FEATURES] = torch.stack(
                [self.features[idx, crop[:, 0]], self.features[successor, crop[:, 1]]], 1
            )
            batch[f"{FEATURES}_is_pad"] = self.is_pad[idx]
        batch["task"] = [self.tasks[i] for i in indices]
        return [Row(batch, i) for i in range(len(indices))]


class Row(Mapping):
    """Sample ``i`` of a batch :meth:`PolicyFrames.__getitems__` made: any collate reads it as LeRobot's item."""

    __slots__ = ("batch", "i")

    def __init__(self, batch: dict[str, Any], i: int):
        self.batch, self.i = batch, i

    def __getitem__(self, key: str) -> Any:
        return self.batch[key][self.i]

    def __iter__(self):
        return iter(self.batch)

    def __len__(self) -> int:
        return len(self.batch)


def collate_rows(rows: list[Row], *, collate_fn_map: dict | None = None) -> dict[str, Any]:
    """``default_collate`` of rows: their batch as made, when they are that whole batch in order; else each
    key collated from the rows, as for any sample."""
    batch = rows[0].batch
    if len(rows) == len(batch["task"]) and all(r.batch is batch and r.i == i for i, r in enumerate(rows)):
        return dict(batch)
    return {key: collate([r[key] for r in rows], collate_fn_map=collate_fn_map) for key in batch}


# torch's documented extension of default_collate (lerobot-train's collate for datasets without language)
default_collate_fn_map[Row] = collate_rows


def crop_features(encoder: Any, frames: dict[str, torch.Tensor], generator: torch.Generator) -> torch.Tensor:
    """``(N, NUM_CROPS, feature_dim)``: each frame's NUM_CROPS independent random crops through ``encoder``."""
    n = len(next(iter(frames.values())))
    chunks = []
    for start in range(0, n, DECODE_CHUNK // NUM_CROPS):
        rows = {k: v[start : start + DECODE_CHUNK // NUM_CROPS] for k, v in frames.items()}
        crops = {k: v.unsqueeze(1).expand(-1, NUM_CROPS, *v.shape[1:]) for k, v in rows.items()}
        chunks.append(encoder(crops, random_crop=True, generator=generator))
    return torch.cat(chunks)


def _decode(dataset: Any, columns: list[str], images: set[str]) -> dict[str, torch.Tensor]:
    from lerobot.datasets.io_utils import hf_transform_to_torch

    hf = dataset.hf_dataset.select_columns(columns)
    hf.set_transform(hf_transform_to_torch)
    chunks: dict[str, list[torch.Tensor]] = {k: [] for k in columns}
    for start in range(0, len(hf), DECODE_CHUNK):
        rows = hf[start : start + DECODE_CHUNK]
        for key in columns:
            values = torch.stack(list(rows[key]))
            # ToTensor's x / 255 of a uint8 frame: stored as that uint8, it returns the same float
            chunks[key].append(values.mul(255).round().to(torch.uint8) if key in images else values)
    return {k: torch.cat(v) for k, v in chunks.items()}


def for_policy(dataset: Any, policy: Any) -> Any:
    """``dataset`` as ``policy`` reads it: PolicyFrames for this package's policies on a LeRobotDataset."""
    from lerobot.datasets import LeRobotDataset

    from lerobot_o2o.policies.feature_config import FeaturePolicyConfig

    if not isinstance(policy, FeaturePolicyConfig) or not isinstance(dataset, LeRobotDataset):
        return dataset
    encoder = None
    if policy.uses_pixels and not policy.finetune_encoder and policy.encoder_config is None:
        # a fresh policy's frozen encoder is the pretrained one (FeaturePolicy._make_encoder)
        from lerobot_o2o.encoders.features import FrozenEncoder

        encoder = FrozenEncoder.from_pretrained(policy.encoder_path)
    return PolicyFrames(dataset, read_keys(policy, dataset.meta.features), encoder)


def install() -> None:
    """Wrap lerobot-train's dataset factory (when lerobot-train is the running command) with for_policy."""
    module = sys.modules.get("lerobot.scripts.lerobot_train")
    if module is None or getattr(module.make_train_eval_datasets, "for_o2o_policies", False):
        return
    make = module.make_train_eval_datasets

    @functools.wraps(make)
    def make_train_eval_datasets(cfg, *args, **kwargs):
        dataset, eval_dataset = make(cfg, *args, **kwargs)
        dataset = for_policy(dataset, cfg.trainable_config)
        if eval_dataset is not None:
            eval_dataset = for_policy(eval_dataset, cfg.trainable_config)
        if isinstance(dataset, PolicyFrames) and cfg.num_workers > 0:
            # a batch is a few reads of memory (1.5 ms for 256 Reach samples, through 4 workers 17 ms:
            # experiments/lerobot_train_loader.py), and each worker would hold a copy of the decoded frames
            logging.info(
                f"lerobot_o2o: the {cfg.trainable_config.type} policy's frames are held in memory, so they load in "
                f"the training process (num_workers 0 in place of {cfg.num_workers})"
            )
            cfg.num_workers = 0
        return dataset, eval_dataset

    make_train_eval_datasets.for_o2o_policies = True
    module.make_train_eval_datasets = make_train_eval_datasets
