"""Time to record the 10-episode, three-camera expert dataset of each task (rendering + PNG + parquet).

python benchmarks/record_time.py [--episodes 10] [--out benchmarks/results/record_time.json]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from lerobot_o2o.data.record import RecordingSpec, record
from lerobot_o2o.envs import TASKS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--out", default="benchmarks/results/record_time.json")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for task in TASKS:
            start = time.perf_counter()
            ds = record(
                RecordingSpec(task=task, num_episodes=args.episodes), f"bench/{task}", Path(tmp) / task
            )
            seconds = time.perf_counter() - start
            size_mb = sum(p.stat().st_size for p in ds.root.rglob("*") if p.is_file()) / 1e6
            rows.append(
                {
                    "task": task,
                    "episodes": args.episodes,
                    "frames": ds.num_frames,
                    "seconds": seconds,
                    "size_mb": size_mb,
                }
            )
            print(rows[-1], flush=True)
    from lerobot_o2o.utils.io import write_json

    write_json(Path(args.out), {"rows": rows})
    print("\n| task | episodes | frames | seconds | size (MB) |\n|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['task']} | {r['episodes']} | {r['frames']} | {r['seconds']:.1f} | {r['size_mb']:.1f} |")


if __name__ == "__main__":
    main()
