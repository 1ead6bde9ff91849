"""The main job on the shipped default (``make quickstart``): grows with the pipeline.

Now: record a fresh 10-episode, three-camera Reach expert dataset into ``outputs/quickstart/``, load it
back with plain ``LeRobotDataset``, save a contact sheet of its three views, and print where everything is.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from lerobot_o2o.scripts.cli import run_cli


@dataclass
class QuickstartConfig:
    task: str = "reach"  # the small task the main job runs on
    num_episodes: int = 10  # demos to record (the paper's 10)
    seed: int = 0  # reset seed of the first episode
    output_dir: str = "outputs/quickstart"  # everything the job writes goes here (replaced on each run)


def run(cfg: QuickstartConfig) -> None:
    import numpy as np
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from PIL import Image

    from lerobot_o2o.data.record import RecordingSpec, record
    from lerobot_o2o.scripts.record import summary

    out = Path(cfg.output_dir)
    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    print(f"[1/2] recording {cfg.num_episodes} {cfg.task} expert episodes (three cameras, 100x100)")
    spec = RecordingSpec(task=cfg.task, num_episodes=cfg.num_episodes, seed=cfg.seed)
    root = out / f"{cfg.task}_expert"
    record(spec, repo_id=f"lerobot_o2o/{cfg.task}_expert", root=root)

    print("[2/2] loading it back with LeRobotDataset and saving a contact sheet")
    dataset = LeRobotDataset(f"lerobot_o2o/{cfg.task}_expert", root=root, video_backend="pyav")
    frames = [dataset[i] for i in (0, len(dataset) // 2, len(dataset) - 1)]
    sheet = np.concatenate(
        [
            np.concatenate(
                [(f[k].permute(1, 2, 0).numpy() * 255).astype(np.uint8) for k in dataset.meta.camera_keys], 1
            )
            for f in frames
        ],
        0,
    )
    sheet_path = out / "contact_sheet.png"
    Image.fromarray(sheet).save(sheet_path)

    print("\n" + summary(dataset))
    print(
        f"  views (rows: first, middle, last frame; columns: {', '.join(k.split('.')[-1] for k in dataset.meta.camera_keys)}): {sheet_path}"
    )
    print(f"done in {time.perf_counter() - start:.0f} s; results under {out}/")


def main(args: list[str] | None = None) -> None:
    run_cli("lerobot-o2o-quickstart", QuickstartConfig, run, args)


if __name__ == "__main__":
    main()
