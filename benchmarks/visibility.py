"""What the cameras show of the block, the goal marker and the gripper, over the frames of the shipped demos.

    python benchmarks/visibility.py [--rigs paper workspace] [--tasks reach push pick_and_place] [--dataset_kind expert]

Replays every episode of ``datasets/<task>_<kind>`` (its reset seed and recorded actions: the demos' own
motion) under each camera rig (``lerobot_o2o.envs.cameras.RIGS``; markers are sites, so the motion is the
same under every rig) and counts, per camera and frame, the unoccluded pixels of each object in a MuJoCo
segmentation render at the dataset's image size (``lerobot_o2o.envs.visibility``). Per task and camera:
the median pixels over all frames, the pixels at the episodes' first frame, and the share of frames in
which an object covers at least 10 pixels. Writes ``benchmarks/results/visibility.json`` (keyed
``<rig>/<task>_<kind>``) and prints the table (docs/benchmarks.md, "Camera rig").
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
VISIBLE = 10  # pixels: "visible in a frame"


def measure(task: str, kind: str, rig: str) -> dict:
    import pandas as pd

    from lerobot_o2o.envs import CAMERA_NAMES, O2OFetchEnv
    from lerobot_o2o.envs.visibility import OBJECTS, Visibility

    root = ROOT / "datasets" / f"{task}_{kind}"
    info = json.loads((root / "meta" / "info.json").read_text())
    size = info["features"]["observation.images.global"]["shape"][0]
    episodes = pd.concat(pd.read_parquet(p) for p in sorted((root / "meta" / "episodes").rglob("*.parquet")))
    frames = pd.concat(pd.read_parquet(p) for p in sorted((root / "data").rglob("*.parquet")))
    env = O2OFetchEnv(task, image_size=size, camera_rig=rig)
    seen = Visibility(env)
    counts = {c: {o: [] for o in OBJECTS} for c in CAMERA_NAMES}
    first = {c: {o: [] for o in OBJECTS} for c in CAMERA_NAMES}
    for _, episode in episodes.iterrows():
        env.reset(seed=int(episode["seed"]))
        actions = np.stack(frames[frames["episode_index"] == episode["episode_index"]]["action"].to_numpy())
        for t, action in enumerate(actions):  # the frame before each action, as the dataset stores it
            for camera in CAMERA_NAMES:
                for name, value in seen.pixels(camera).items():
                    counts[camera][name].append(value)
                    if t == 0:
                        first[camera][name].append(value)
            env.step(action.astype(np.float32))
    seen.close()
    env.close()
    out = {}
    for camera in CAMERA_NAMES:
        out[camera] = {
            name: {
                "median_px": float(np.median(counts[camera][name])),
                "median_px_first_frame": float(np.median(first[camera][name])),
                "visible_share": float(np.mean(np.asarray(counts[camera][name]) >= VISIBLE)),
            }
            for name in OBJECTS
            if not (task == "reach" and name == "block")
        }
    return {"frames": len(counts["global"]["goal"]), "image_size": size, "cameras": out}


def main() -> None:
    sys.path.insert(0, str(ROOT))
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--rigs", nargs="+", default=["paper", "workspace"])
    parser.add_argument("--tasks", nargs="+", default=["reach", "push", "pick_and_place"])
    parser.add_argument("--dataset_kind", default="expert", choices=["expert", "non_expert"])
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "visibility.json")
    args = parser.parse_args()
    from lerobot_o2o.utils.io import write_json

    results = json.loads(args.out.read_text()) if args.out.exists() else {}
    results = {k: v for k, v in results.items() if "/" in k}  # (older files were not keyed by rig)
    for rig in args.rigs:
        for task in args.tasks:
            results[f"{rig}/{task}_{args.dataset_kind}"] = measure(task, args.dataset_kind, rig)
    write_json(args.out, results)
    print(table(results))


def table(results: dict) -> str:
    lines = [
        f"| rig | dataset | camera | object | median px | px at reset | frames with >= {VISIBLE} px |",
        "|---|---|---|---|---|---|---|",
    ]
    for key, result in results.items():
        rig, name = key.split("/")
        for camera, objects in result["cameras"].items():
            for obj, m in objects.items():
                lines.append(
                    f"| {rig} | {name} | {camera} | {obj} | {m['median_px']:.0f} | "
                    f"{m['median_px_first_frame']:.0f} | {m['visible_share']:.0%} |"
                )
    return "\n".join(lines)


if __name__ == "__main__":
    main()
