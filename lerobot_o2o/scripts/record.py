"""``lerobot-o2o-record``: record scripted-expert episodes of a Fetch task into a LeRobot v3 dataset.

Examples::

    lerobot-o2o-record --task=reach --num_episodes=10 --dataset.root=datasets/reach_expert
    lerobot-o2o-record --config_path=configs/data/record/push_non_expert.json --overwrite=true
    lerobot-o2o-record --task=reach --dataset.repo_id=me/reach_expert --dataset.push_to_hub=true

Bad input (unknown task or camera, a render size below the crop size, an existing dataset folder) stops
with one line naming the problem and the fix, before anything is written.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_o2o.encoders.config import MIN_CROP_SIZE
from lerobot_o2o.envs import CAMERA_NAMES, check_cameras, check_task
from lerobot_o2o.envs.cameras import DEFAULT_RIG, check_rig
from lerobot_o2o.errors import ConfigError
from lerobot_o2o.scripts.cli import run_cli


@dataclass
class DatasetOutputConfig:
    repo_id: str | None = None  # "<user>/<name>"; default: "lerobot_o2o/<task>_<mode>"
    root: str | None = None  # local folder; default: datasets/<task>_<mode>
    push_to_hub: bool = False  # push with LeRobot's push_to_hub once recorded (needs repo_id and a token)
    private: bool | None = None  # Hub visibility when the repo is created (None: the org default)
    branch: str | None = None  # push to this branch instead of main


@dataclass
class RecordConfig:
    task: str = "reach"  # reach | push | pick_and_place
    mode: str = "expert"  # expert: keep successful episodes only; non_expert: degraded expert, keep all
    num_episodes: int = 10  # episodes in the dataset (the paper uses 10 demos)
    seed: int = 0  # episode attempt k is reset with seed + k
    cameras: list[str] = field(default_factory=lambda: list(CAMERA_NAMES))  # global,wrist = no GSI
    image_size: int = 100  # square render size; the encoder crops curl.crop_size (84) px out of it
    camera_rig: str = DEFAULT_RIG  # envs/cameras.py RIGS: the global camera's framing and the goal marker
    multisampling: bool = False  # MSAA 4x (smoother edges, ~2x render cost)
    max_attempts: int | None = None  # give up after this many episodes (default 3 * num_episodes + 10)
    overwrite: bool = False  # replace an existing dataset folder (atomically, once the new one is complete)
    dataset: DatasetOutputConfig = field(default_factory=DatasetOutputConfig)

    def __post_init__(self):
        check_task(self.task)
        self.cameras = list(check_cameras(self.cameras))
        check_rig(self.camera_rig)
        # pretraining picks the crop (84 by default, CURL / FERM's): below 84 px, --curl.crop_size <= image_size
        if self.image_size < MIN_CROP_SIZE:
            raise ConfigError(
                f"image_size={self.image_size} is below the encoder's smallest crop ({MIN_CROP_SIZE} px): "
                f"use --image_size >= {MIN_CROP_SIZE} (default 100)"
            )
        name = f"{self.task}_{self.mode}"
        self.dataset.repo_id = self.dataset.repo_id or f"lerobot_o2o/{name}"
        self.dataset.root = self.dataset.root or str(Path("datasets") / name)
        if self.dataset.push_to_hub and not re.fullmatch(r"[\w.-]+/[\w.-]+", self.dataset.repo_id):
            # checked now, not after the recording it would otherwise follow
            raise ConfigError(
                f"invalid --dataset.repo_id={self.dataset.repo_id!r}: use '<namespace>/<name>', e.g. me/reach_expert"
            )


def run(cfg: RecordConfig):
    import datasets
    from lerobot_o2o.data.record import RecordingSpec, check_destination, record

    datasets.disable_progress_bars()  # a "Map" bar per saved episode would drown the recording's own

    spec = RecordingSpec(
        task=cfg.task,
        mode=cfg.mode,
        num_episodes=cfg.num_episodes,
        seed=cfg.seed,
        cameras=cfg.cameras,
        image_size=cfg.image_size,
        camera_rig=cfg.camera_rig,
        multisampling=cfg.multisampling,
        max_attempts=cfg.max_attempts,
    )
    check_destination(Path(cfg.dataset.root), cfg.overwrite)  # fail before the slow imports and rendering
    dataset = record(spec, repo_id=cfg.dataset.repo_id, root=cfg.dataset.root, overwrite=cfg.overwrite)
    print(summary(dataset))
    if cfg.dataset.push_to_hub:
        from lerobot_o2o.data.hub import push_dataset

        push_dataset(
            dataset.root, cfg.dataset.repo_id, branch=cfg.dataset.branch, private=cfg.dataset.private
        )
        print(f"pushed to the Hub as {cfg.dataset.repo_id}")
    return dataset


def summary(dataset) -> str:
    import json

    from lerobot_o2o.data.record import RECORDING_INFO

    info = json.loads((Path(dataset.root) / RECORDING_INFO).read_text())
    size_mb = sum(p.stat().st_size for p in Path(dataset.root).rglob("*") if p.is_file()) / 1e6
    spec = info["spec"]
    return (
        f"{spec['task']}/{spec['mode']}: {info['episodes']} episodes, {info['frames']} frames, "
        f"cameras {','.join(spec['cameras'])} at {spec['image_size']}px -> {dataset.root} ({size_mb:.1f} MB)\n"
        f"  success at the final step: {info['success_rate_kept']:.0%} of kept episodes, "
        f"{info['success_rate_all_attempts']:.0%} of {info['attempts']} attempts; recorded in {info['seconds']} s"
    )


def main(args: list[str] | None = None) -> None:
    run_cli("lerobot-o2o-record", RecordConfig, run, args)


if __name__ == "__main__":
    main()
