"""Contact sheets of the three views per task: ``docs/cameras_<task>.png``.

    python benchmarks/contact_sheets.py [--size 100] [--seed 3]

Columns: global, wrist, goal. Rows: an expert episode at reset, mid-way and at its last step. Images are
rendered at the size the agent sees (default 100 px) and scaled up 2x (nearest) for viewing.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from PIL import Image, ImageDraw

from lerobot_o2o.envs import CAMERA_NAMES, TASKS, O2OFetchEnv
from lerobot_o2o.experts import make_expert

ROWS = {"reset": 0, "step 20": 20, "step 49": 49}


def sheet(task: str, size: int, seed: int, scale: int = 2) -> Image.Image:
    env = O2OFetchEnv(task, image_size=size)
    expert = make_expert(task)
    obs, _ = env.reset(seed=seed)
    expert.reset()
    frames = {}
    for t in range(50):
        if t in ROWS.values():
            frames[t] = obs["pixels"]
        obs, *_ = env.step(expert.act(env.state))
    env.close()

    label_h, pad = 14, 2
    cell = size * scale
    out = Image.new("RGB", (3 * (cell + pad), label_h + len(ROWS) * (cell + pad)), "white")
    draw = ImageDraw.Draw(out)
    for j, cam in enumerate(CAMERA_NAMES):
        draw.text((j * (cell + pad) + 4, 1), cam, fill="black")
    for i, (name, t) in enumerate(ROWS.items()):
        for j, cam in enumerate(CAMERA_NAMES):
            img = Image.fromarray(frames[t][cam]).resize((cell, cell), Image.NEAREST)
            xy = (j * (cell + pad), label_h + i * (cell + pad))
            out.paste(img, xy)
            if j == 0:
                draw.text((xy[0] + 3, xy[1] + 3), name, fill="black")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=100)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--out-dir", default="docs")
    args = parser.parse_args()
    Path(args.out_dir).mkdir(exist_ok=True)
    for task in TASKS:
        path = Path(args.out_dir) / f"cameras_{task}.png"
        sheet(task, args.size, args.seed).save(path)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
