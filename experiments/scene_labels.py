"""How close the scene-block labels (encoders/scene.py) come to the simulator's block, per dataset: the table
"The labels" in docs/experiments/push-scene-block.md.

The labels are image positions; a quadratic map from them to the table's x, y, fitted on the labelled
frames for this check only, turns them into centimetres. Also counted: labelled frames and episodes, and
labelled frames whose true block had moved more than 1 cm from where it started.

    python experiments/scene_labels.py outputs/datasets/push_expert_64_unmarked outputs/datasets/push_expert_64_unmarked_100 \
      outputs/datasets/push_non_expert_64_unmarked_100
"""

import argparse
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def score(root: Path, image_size: int) -> dict:
    from lerobot_o2o.encoders.dataset import load_frames
    from lerobot_o2o.encoders.scene import scene_blocks

    frames = load_frames(root, ["global"], image_size, repo_id=f"lerobot_o2o/{root.name}")
    labels = scene_blocks(frames.images["global"].numpy(), frames.episode_index)
    seen = ~np.isnan(labels[:, 0])
    block = frames.environment_state[:, :2].astype(np.float64)
    episodes, starts = np.unique(frames.episode_index, return_index=True)
    start_of = dict(zip(episodes, starts, strict=True))
    moved = np.array(
        [np.linalg.norm(block[i] - block[start_of[e]]) for i, e in enumerate(frames.episode_index)]
    )
    u = labels[seen].astype(np.float64)
    design = np.c_[u, u**2, u[:, :1] * u[:, 1:], np.ones(len(u))]
    rmse = []
    for axis in range(2):
        coef, *_ = np.linalg.lstsq(design, block[seen, axis], rcond=None)
        rmse.append(100 * float(np.sqrt(np.mean((block[seen, axis] - design @ coef) ** 2))))
    return {
        "labelled_frames": int(seen.sum()),
        "frames": len(seen),
        "labelled_episodes": len(np.unique(frames.episode_index[seen])),
        "episodes": len(episodes),
        "rmse_cm_xy": [round(r, 2) for r in rmse],
        "labelled_frames_block_moved_over_1cm": int((moved[seen] > 0.01).sum()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("datasets", nargs="+", type=Path)
    parser.add_argument("--image_size", type=int, default=64, help="the datasets' frame size")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "scene_labels.json")
    args = parser.parse_args()
    from lerobot_o2o.utils.io import write_json

    results = {root.name: score(root, args.image_size) for root in args.datasets}
    write_json(args.out, results)
    for name, row in results.items():
        print(name, row)


if __name__ == "__main__":
    main()
