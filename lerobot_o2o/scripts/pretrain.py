"""``lerobot-o2o-pretrain``: pretrain a CURL encoder on the frames of a LeRobot dataset.

Examples::

    lerobot-o2o-pretrain --config_path=configs/data/pretrain/reach.json
    lerobot-o2o-pretrain --dataset.root=datasets/push_expert --output_dir=outputs/encoders/push_expert
    lerobot-o2o-pretrain --dataset.root=datasets/push_expert --curl.cameras='[global,wrist]'   # no GSI view
    lerobot-o2o-pretrain --dataset.repo_id=lerobot_o2o/reach_expert --push_to_hub=true --repo_id=me/curl_reach

Writes ``--output_dir`` (atomically: a hidden sibling renamed into place once complete) with the encoder
(``model.safetensors`` + ``config.json``), a ``README.md`` card, ``metrics.json`` (the loss / contrastive
accuracy log) and ``train_config.json`` (this run's full config; ``--config_path`` accepts it to rerun).
Load it with ``FrozenEncoder.from_pretrained(<folder or repo id>)``. Bad input (a camera the dataset lacks,
images of another size, image_size < crop_size, an existing output folder) stops with one line, exit 2.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_o2o.encoders.config import CurlConfig
from lerobot_o2o.envs import CAMERA_NAMES
from lerobot_o2o.errors import ConfigError
from lerobot_o2o.scripts.cli import run_cli


@dataclass
class DatasetInputConfig:
    repo_id: str | None = None  # "<ns>/<name>" on the Hub; downloaded unless --dataset.root holds it already
    root: str | None = None  # local dataset folder (e.g. datasets/reach_expert); works offline
    revision: str | None = None  # Hub revision (branch, tag, commit) when downloading


@dataclass
class PretrainConfig:
    dataset: DatasetInputConfig = field(default_factory=DatasetInputConfig)
    curl: CurlConfig = field(default_factory=CurlConfig)  # cameras, sizes, architecture, updates, lr, seed
    output_dir: str | None = None  # default: outputs/encoders/<dataset name>[_<cameras> when not all three]
    overwrite: bool = False  # replace an existing --output_dir (atomically, once the new one is complete)
    log_every: int = 100  # log loss and contrastive accuracy (averaged over the window) every N updates
    device: str = "cpu"  # cpu | cuda | auto (cuda when available)
    # torch intra-op threads; 0 = auto: OMP_NUM_THREADS where set, else one per core other processes leave
    # idle (utils/threads.py: two threads beside two busy processes ran 8x slower than one)
    torch_threads: int = 0
    push_to_hub: bool = False  # upload the output folder to the Hub model repo --repo_id once written
    repo_id: str | None = None  # "<ns>/<name>" model repo for --push_to_hub
    private: bool | None = None  # visibility of a repo the push creates (None: the Hub's default)

    def __post_init__(self):
        if self.dataset.repo_id is None and self.dataset.root is None:
            raise ConfigError(
                "no dataset given: pass --dataset.root=<folder> (e.g. datasets/reach_expert) "
                "and/or --dataset.repo_id=<ns/name>"
            )
        if self.push_to_hub and not self.repo_id:
            raise ConfigError("--push_to_hub=true needs the model repo: pass --repo_id=<namespace>/<name>")
        if self.push_to_hub and not re.fullmatch(r"[\w.-]+/[\w.-]+", self.repo_id):
            # checked now, not after the training it would otherwise follow
            raise ConfigError(
                f"invalid --repo_id={self.repo_id!r}: use '<namespace>/<name>', e.g. me/curl_reach"
            )
        if self.torch_threads < 0:
            raise ConfigError(f"torch_threads={self.torch_threads}: pass 0 (auto) or a number of threads")
        if self.log_every < 1:
            raise ConfigError(f"log_every={self.log_every}: pass --log_every=1 or more")
        if self.output_dir is None:
            name = Path(self.dataset.root).name if self.dataset.root else self.dataset.repo_id.split("/")[-1]
            if self.curl.cameras != list(CAMERA_NAMES):
                name += "_" + "_".join(self.curl.cameras)
            self.output_dir = str(Path("outputs") / "encoders" / name)


def run(cfg: PretrainConfig) -> Path:
    from lerobot_o2o.utils.run_lock import run_lock

    with run_lock(cfg.output_dir):  # one writer per output folder
        return _run(cfg)


def _run(cfg: PretrainConfig) -> Path:
    import torch

    from lerobot_o2o.utils.threads import idle_cores, threads_asked

    torch.set_num_threads(cfg.torch_threads or threads_asked() or idle_cores())

    from lerobot_o2o.data.load import check_dataset_values, dataset_camera_rig, open_dataset
    from lerobot_o2o.encoders.dataset import load_frames
    from lerobot_o2o.encoders.hindsight import hindsight_blocks, hindsight_goals
    from lerobot_o2o.encoders.pretrain import check_output_dir, pretrain, write_output
    from lerobot_o2o.envs.cameras import check_rig

    check_output_dir(Path(cfg.output_dir), cfg.overwrite)  # before loading anything
    dataset = open_dataset(cfg.dataset.repo_id, cfg.dataset.root, cfg.dataset.revision)
    cfg.curl.camera_rig = dataset_camera_rig(dataset)  # what the frames show; the trainer checks it
    curl = cfg.curl
    if curl.scene_block_weight and curl.camera_rig is not None:
        rig = check_rig(curl.camera_rig)
        if rig.draws_goal:
            raise ConfigError(
                f"scene_block_weight={curl.scene_block_weight} finds the block as what differs between the "
                f"episodes' first global views, and dataset {dataset.repo_id!r} was rendered with the "
                f"{rig.name!r} rig, whose goal marker differs too: record it with --camera_rig=workspace_unmarked, "
                "or use --curl.scene_block_weight=0"
            )
    labels = {  # the columns the label terms read: checked for non-finite values before any work
        "observation.state": curl.hindsight_goal_weight or curl.hindsight_block_weight,
        "observation.environment_state": curl.environment_state_weight,
    }
    if any(labels.values()) or curl.action_weight:
        check_dataset_values(dataset, [k for k, used in labels.items() if used])
    frames = load_frames(dataset, cfg.curl.cameras, cfg.curl.image_size)
    actions = None if frames.action is None else torch.from_numpy(frames.action)
    env_state = None if frames.environment_state is None else torch.from_numpy(frames.environment_state)
    goals = blocks = None  # label-free position targets, from proprioception, actions and reward
    if cfg.curl.hindsight_goal_weight and frames.state is not None and frames.reward is not None:
        goals = torch.from_numpy(hindsight_goals(frames.state[:, :3], frames.reward, frames.episode_index))
    if cfg.curl.hindsight_block_weight and frames.state is not None and frames.action is not None:
        gripper, fingers = frames.state[:, :3], frames.state[:, 3:5]
        blocks = torch.from_numpy(hindsight_blocks(gripper, fingers, frames.action, frames.episode_index))
    result = pretrain(
        cfg.curl,
        frames.stacked(cfg.curl.cameras),
        log_every=cfg.log_every,
        device=cfg.device,
        actions=actions,
        environment_state=env_state,
        hindsight_goal=goals,
        hindsight_block=blocks,
        episode_index=frames.episode_index,
    )
    data = {
        "source": frames.source,
        "repo_id": dataset.repo_id,
        "root": str(dataset.root),
        "episodes": frames.num_episodes,
        "frames": len(frames),
    }
    out = write_output(
        result, cfg.output_dir, train_config=dataclasses.asdict(cfg), data=data, overwrite=cfg.overwrite
    )
    final = result.final
    print(
        f"CURL encoder ({','.join(cfg.curl.cameras)} -> {cfg.curl.feature_dim}-d) trained on {data['frames']} "
        f"frames of {data['source']}: {cfg.curl.updates} updates in {result.seconds:.0f} s, final loss "
        f"{final['loss']:.4f}, contrastive accuracy {final['accuracy']:.3f} -> {out}"
    )
    if cfg.push_to_hub:
        from lerobot_o2o.encoders.checkpoint import push_encoder

        commit = push_encoder(out, cfg.repo_id, private=cfg.private)
        print(f"pushed {out} to the Hub as {cfg.repo_id} (commit {commit})")
    return out


def main(args: list[str] | None = None) -> None:
    run_cli("lerobot-o2o-pretrain", PretrainConfig, run, args)


if __name__ == "__main__":
    main()
