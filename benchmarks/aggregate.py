"""Aggregate every benchmark cell under benchmarks/results/ into table.md, the learning-curve PNGs, the Reach
offline-to-online ablation figure, the PickAndPlace GSI figure and cells.json.

    python benchmarks/aggregate.py [--results benchmarks/results] [--page docs/benchmarks.md]

With ``--page``, the table and the figures also replace that page's block between its
``<!-- benchmark-table:start`` and ``<!-- benchmark-table:end -->`` markers.
"""

import argparse
import os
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
    parser.add_argument("--page", type=Path, default=None, help="embed the table and figures in this page")
    args = parser.parse_args()
    written = aggregate(args.results)
    table = Path(written["table"]).read_text()
    print(table)
    print(f"{written['cells']} cells; figures: " + ", ".join(str(p) for p in written["figures"]))
    if args.page:
        embed(args.page, table, [Path(p) for p in written["figures"]])


def embed(page: Path, table: str, figures: list[Path]) -> None:
    text = page.read_text()
    start = text.index("<!-- benchmark-table:start")
    start = text.index("-->", start) + len("-->")
    end = text.index("<!-- benchmark-table:end -->")
    root = page.resolve().parent
    images = "\n\n".join(f"![{p.name}]({os.path.relpath(p.resolve(), root)})" for p in sorted(figures))
    page.write_text(f"{text[:start]}\n\n{table.strip()}\n\n{images}\n\n{text[end:]}")
    print(f"embedded in {page}")


if __name__ == "__main__":
    main()
