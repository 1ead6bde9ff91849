"""What the keypoint readout's form costs in an update of the PickAndPlace pixel recipe: the readout as it
is (``SpatialSoftmax.forward``: one batched product, the temperature folded into the 1x1 conv's weights)
against the form before it (the 1x1 conv, then the maps divided by the temperature), the same function.
Interleaved in one process on the same trainer and batches (blocks of 5 updates, alternating), so load from
other processes falls on both alike.

    python experiments/readout_cost.py --blocks 16

Needs the recipe's demos and encoder (``configs/recipes/pick_and_place_pixels.json``: lerobot-o2o-record
and lerobot-o2o-pretrain with its configs under configs/data/). Prints one JSON line and writes it to
``benchmarks/results/readout_cost.json``: ms per update (median and min over the blocks' updates) per form.
"""

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]


def conv_then_divide(self, x):
    maps = self.keypoints(x).flatten(2)
    attention = torch.softmax(maps / self.log_temperature.exp(), dim=-1)
    return (attention @ self.grid).flatten(1)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--blocks", type=int, default=16, help="blocks of 5 updates per form")
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    sys.path.insert(0, str(ROOT))
    import draccus

    from lerobot_o2o.encoders.model import SpatialSoftmax
    from lerobot_o2o.rl.trainer import TrainConfig, Trainer
    from lerobot_o2o.utils.io import write_json
    from lerobot_o2o.utils.provenance import provenance

    torch.set_num_threads(1)
    forms = {"conv_then_divide": conv_then_divide, "batched_product": SpatialSoftmax.forward}
    times = {name: [] for name in forms}
    config = ROOT / "configs" / "recipes" / "pick_and_place_pixels.json"
    with tempfile.TemporaryDirectory() as tmp:
        flags = [
            f"--output_dir={tmp}/run",
            "--env_process=false",
            "--eval.background=false",
            "--eval.episodes=1",
        ]
        trainer = Trainer(draccus.parse(TrainConfig, str(config), args=flags))
        trainer.load_demos()
        t = trainer.policy.config.offline_steps + trainer.policy.config.transition_steps // 2  # the hand-over
        for _ in range(3):
            trainer.update(t)
        try:
            for _ in range(args.blocks):
                for name, forward in forms.items():
                    SpatialSoftmax.forward = forward
                    for _ in range(5):
                        tic = time.perf_counter()
                        trainer.update(t)
                        times[name].append((time.perf_counter() - tic) * 1000)
        finally:
            SpatialSoftmax.forward = forms["batched_product"]
            trainer.close()
    result = {
        "ms_per_update": {
            name: {"median": round(statistics.median(v), 1), "min": round(min(v), 1), "n": len(v)}
            for name, v in times.items()
        },
        "config": str(config.relative_to(ROOT)),
        "threads": 1,
        "load_average_at_end": round(os.getloadavg()[0], 2),
        **provenance(),
    }
    write_json(ROOT / "benchmarks" / "results" / "readout_cost.json", result)
    print(json.dumps(result["ms_per_update"]))


if __name__ == "__main__":
    main()
