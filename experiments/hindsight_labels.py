"""How close are the hindsight labels to the simulator's true goal and block? One row per dataset.

    python experiments/hindsight_labels.py [datasets/reach_expert outputs/datasets/reach_non_expert_64_200 ...]

The labels (lerobot_o2o/encoders/hindsight.py) read only the gripper, the fingers, the actions and the
reward; ``observation.environment_state`` (block xyz, goal xyz) is read here to score them, never by them.
Defaults: the six shipped datasets.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from lerobot_o2o.encoders.hindsight import hindsight_blocks, hindsight_goals

SHIPPED = [f"datasets/{t}_{m}" for t in ("reach", "push", "pick_and_place") for m in ("expert", "non_expert")]


def score(root: Path) -> str:
    table = pd.concat([pd.read_parquet(f) for f in sorted((root / "data").glob("*/*.parquet"))])
    state = np.stack(table["observation.state"].to_numpy())
    truth = np.stack(table["observation.environment_state"].to_numpy())
    episodes = table["episode_index"].to_numpy()
    goals = hindsight_goals(state[:, :3], np.stack(table["next.reward"].to_numpy()), episodes)
    blocks = hindsight_blocks(state[:, :3], state[:, 3:5], np.stack(table["action"].to_numpy()), episodes)
    cells = []
    for labels, true in ((goals, truth[:, 3:6]), (blocks, truth[:, 0:3])):
        labelled = ~np.isnan(labels).any(1)
        if not labelled.any():
            cells.append("no label")
            continue
        error = 100 * np.linalg.norm(labels[labelled, :3] - true[labelled], axis=1)
        n_episodes = len(np.unique(episodes[labelled]))
        cells.append(
            f"{n_episodes} of {len(np.unique(episodes))} episodes, {labelled.sum()} of {len(labelled)} frames: "
            f"{error.mean():.1f} / {error.max():.1f}"
        )
    return f"| {root} | {cells[0]} | {cells[1]} |"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("datasets", nargs="*", default=SHIPPED, help="LeRobot dataset folders")
    args = parser.parse_args()
    print("| dataset | goal label: error cm (mean / max) | block label: error cm (mean / max) |")
    print("|---|---|---|")
    for root in args.datasets:
        print(score(Path(root)), flush=True)


if __name__ == "__main__":
    main()
