"""LeRobot's own offline loop on O2O-TD3: wall time and LeRobot's logged ``data_s`` / ``updt_s`` of
``lerobot-train --policy.type=o2o_td3`` on the shipped Reach demos at batch 256, from state and from pixels.

    python benchmarks/lerobot_train_speed.py                       # 2000 steps each -> results/lerobot_train_speed.json
    python benchmarks/lerobot_train_speed.py --steps 200 --obs state --tree /path/to/other/checkout --label before

``--tree`` runs another checkout's package (an older commit's loader) on the same machine, for a before /
after pair. The pixel run reads a CURL encoder of the shipped pretraining config (configs/data/pretrain/reach.json)
at its initial weights: an update costs the same whatever the weights, and nothing here is about success.
LeRobot's own defaults otherwise (4 loader workers, spawned).
"""

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LOG_LINE = re.compile(r"step:(\S+) .*updt_s:([\d.]+) data_s:([\d.]+)")


def random_encoder(out: Path) -> str:
    from lerobot_o2o.encoders.checkpoint import save_encoder
    from lerobot_o2o.encoders.config import CurlConfig
    from lerobot_o2o.encoders.model import PixelEncoder

    spec = json.loads((ROOT / "configs" / "data" / "pretrain" / "reach.json").read_text())["curl"]
    curl = CurlConfig(**spec)
    save_encoder(PixelEncoder(curl), curl, out)
    return str(out)


def run(obs: str, steps: int, tree: Path | None, work: Path) -> dict:
    cmd = [
        str(Path(sys.executable).parent / "lerobot-train"),
        "--policy.type=o2o_td3",
        "--dataset.repo_id=lerobot_o2o/reach_expert",
        f"--dataset.root={ROOT / 'datasets' / 'reach_expert'}",
        "--batch_size=256",
        f"--steps={steps}",
        "--log_freq=100",
        f"--save_freq={steps}",
        "--policy.push_to_hub=false",
        "--policy.device=cpu",
        f"--output_dir={work / obs}",
    ]
    if obs == "pixels":
        cmd.append(f"--policy.encoder_path={random_encoder(work / 'encoder')}")
    env = {**os.environ, "PYTHONPATH": str(tree)} if tree else os.environ
    start = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=work)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        sys.exit(f"lerobot-train ({obs}) failed:\n{proc.stderr[-3000:]}")
    rows = [m.groups() for m in LOG_LINE.finditer(proc.stdout + proc.stderr)]
    later = rows[1:] or rows  # the first window holds the loader workers' start
    return {
        "steps": steps,
        "wall_s": round(wall, 1),
        "updt_s": round(statistics.median(float(r[1]) for r in later), 4),
        "data_s": round(statistics.median(float(r[2]) for r in later), 4),
        "log": [{"step": r[0], "updt_s": float(r[1]), "data_s": float(r[2])} for r in rows],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--obs", nargs="+", default=["state", "pixels"], choices=["state", "pixels"])
    parser.add_argument("--tree", type=Path, help="another checkout whose package lerobot-train imports")
    parser.add_argument("--label", default="head", help="the key these runs take in the results file")
    parser.add_argument(
        "--out", type=Path, default=ROOT / "benchmarks" / "results" / "lerobot_train_speed.json"
    )
    args = parser.parse_args()

    from lerobot_o2o.utils.provenance import provenance

    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        runs = {obs: run(obs, args.steps, args.tree, Path(tmp)) for obs in args.obs}
    results = json.loads(args.out.read_text()) if args.out.exists() else {}
    tree = args.tree or ROOT
    commit = subprocess.run(["git", "-C", str(tree), "rev-parse", "HEAD"], capture_output=True, text=True)
    results[args.label] = {
        "commit": commit.stdout.strip(),
        "load_average_at_start": round(load, 2),
        "cores": os.cpu_count(),
        "provenance": provenance(),
        "runs": runs,
    }
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    for obs, r in runs.items():
        print(
            f"{args.label} {obs}: {r['steps']} steps in {r['wall_s']} s; data_s {r['data_s']}, updt_s {r['updt_s']}"
        )


if __name__ == "__main__":
    main()
