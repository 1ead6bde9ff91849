"""What one gradient update costs, in this process, for the two algorithms of the actor–learner head-to-head:
LeRobot 0.6.1's SAC (``configs/lerobot_rl/sac/pick_and_place.json``: its defaults, on batches of the task's
state shapes) and the O2O-TD3 PickAndPlace state recipe (``configs/recipes/pick_and_place_state.json``,
``Trainer.update`` on its demo buffer), both at batch 256 on the same number of torch threads.

    python experiments/update_cost.py --threads 1 --updates 30

Prints one JSON line: milliseconds per update for each (median of 3 timed blocks) and their parameter counts.
"""

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def timed(update, updates: int) -> float:
    for _ in range(3):  # (warm-up)
        update()
    blocks = []
    for _ in range(3):
        tic = time.perf_counter()
        for _ in range(updates):
            update()
        blocks.append((time.perf_counter() - tic) / updates * 1000)
    return round(statistics.median(blocks), 1)


def sac_update(batch_size: int):
    import draccus
    import torch
    from lerobot.policies import make_policy
    from lerobot.rl.algorithms.factory import make_algorithm
    from lerobot.rl.train_rl import TrainRLServerPipelineConfig

    config = ROOT / "configs" / "lerobot_rl" / "sac" / "pick_and_place.json"
    out = Path(tempfile.mkdtemp()) / "run"
    cfg = draccus.parse(TrainRLServerPipelineConfig, args=[f"--config_path={config}", f"--output_dir={out}"])
    cfg.validate()
    algorithm = make_algorithm(cfg.algorithm, make_policy(cfg.policy, env_cfg=cfg.env))
    algorithm.make_optimizers_and_scheduler()
    shapes = {k: f.shape for k, f in cfg.policy.input_features.items()}

    def batches():
        while True:
            state = {k: torch.randn(batch_size, *shape) for k, shape in shapes.items()}
            yield {
                "state": state,
                "action": torch.rand(batch_size, 4) * 2 - 1,
                "reward": -torch.rand(batch_size),
                "next_state": {k: v + 0.01 for k, v in state.items()},
                "done": torch.zeros(batch_size),
                "truncated": torch.zeros(batch_size),
                "complementary_info": None,
            }

    stream = batches()
    params = sum(p.numel() for p in algorithm.policy.parameters())
    params += sum(p.numel() for p in algorithm.critic_ensemble.parameters())
    return (lambda: algorithm.update(stream)), params


def o2o_update(batch_size: int):
    import draccus

    from lerobot_o2o.rl.trainer import TrainConfig, Trainer

    config = ROOT / "configs" / "recipes" / "pick_and_place_state.json"
    out = Path(tempfile.mkdtemp()) / "run"
    args = [f"--config_path={config}", f"--output_dir={out}", f"--batch_size={batch_size}"]
    args += ["--env_process=false", "--eval.background=false"]
    trainer = Trainer(draccus.parse(TrainConfig, args=args))
    trainer.load_demos()
    step = {"t": 0}

    def update():
        step["t"] += 1
        trainer.update(step["t"])  # (offline phase: t <= offline_steps)

    return update, sum(p.numel() for p in trainer.policy.parameters())


def main() -> None:
    os.chdir(ROOT)
    sys.path.insert(0, str(ROOT))
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--updates", type=int, default=30, help="updates per timed block")
    parser.add_argument("--batch_size", type=int, default=256)
    args = parser.parse_args()

    import lerobot.rl.algorithms  # noqa: F401  (before the plugin registers o2o_td3)
    import torch

    import lerobot_policy_o2o  # noqa: F401
    from lerobot_o2o.lerobot_rl.algorithm import install

    install()
    row = {"threads": args.threads, "batch_size": args.batch_size}
    for name, build in (("sac", sac_update), ("o2o_td3_recipe", o2o_update)):
        update, params = build(args.batch_size)
        torch.set_num_threads(args.threads)  # (the trainer sets its own count when built)
        row[name] = {"ms_per_update": timed(update, args.updates), "parameters": params}
    print(json.dumps(row))


if __name__ == "__main__":
    main()
