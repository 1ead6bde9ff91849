"""What a lerobot-train batch of this package's policies costs to load: LeRobot's DataLoader (batch 256,
shuffled, persistent workers, prefetch 4, cycled as lerobot-train cycles it) over the plugin's dataset of the
Reach demos, in the training process and through 4 spawned workers. Prints ms per batch (the mean of 100).

    MUJOCO_GL=egl python experiments/lerobot_train_loader.py
    PYTHONPATH=/path/to/older/worktree python experiments/lerobot_train_loader.py   # another commit's loader

Numbers depend on what else runs on the cores.
"""

import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    import draccus
    import torch
    from lerobot.configs.train import TrainPipelineConfig
    from lerobot.datasets.factory import make_dataset
    from lerobot.utils.utils import cycle

    import lerobot_policy_o2o  # noqa: F401  (o2o_td3)
    from lerobot_o2o.policies.lerobot_train_data import for_policy

    args = ["--policy.type=o2o_td3", "--dataset.repo_id=lerobot_o2o/reach_expert"]
    args += [f"--dataset.root={ROOT / 'datasets' / 'reach_expert'}", "--policy.push_to_hub=false"]
    cfg = draccus.parse(TrainPipelineConfig, args=args)
    cfg.validate()
    dataset = for_policy(make_dataset(cfg), cfg.policy)  # what lerobot-train gets from the plugin
    print(f"{type(dataset).__name__}: {len(dataset)} samples")
    for workers in (0, 4):
        loader = torch.utils.data.DataLoader(
            dataset,
            batch_size=256,
            shuffle=True,
            num_workers=workers,
            persistent_workers=workers > 0,
            prefetch_factor=4 if workers else None,
        )
        batches = cycle(loader)
        next(batches)  # the workers' start
        times = []
        for _ in range(100):
            start = time.perf_counter()
            next(batches)
            times.append(time.perf_counter() - start)
        print(f"num_workers {workers}: {1000 * statistics.mean(times):.1f} ms per batch")


if __name__ == "__main__":
    main()
