"""Aggregate every benchmark cell under benchmarks/results/ into table.md, the learning-curve PNGs, the Reach
offline-to-online ablation figure, the PickAndPlace GSI figure and cells.json.

    python benchmarks/aggregate.py [--results benchmarks/results]
"""

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    sys.path.insert(0, str(ROOT))
    from lerobot_o2o.bench.report import aggregate

    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results")
    args = parser.parse_args()
    written = aggregate(args.results)
    print(Path(written["table"]).read_text())
    print(f"{written['cells']} cells; figures: " + ", ".join(str(p) for p in written["figures"]))


if __name__ == "__main__":
    main()
