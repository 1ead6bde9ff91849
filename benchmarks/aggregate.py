"""Aggregate every benchmark cell under benchmarks/results/ into table.md, the learning-curve PNGs, the Reach
offline-to-online ablation figure, the PickAndPlace GSI figure and cells.json.

    python benchmarks/aggregate.py [--results benchmarks/results] [--page docs/benchmarks.md] [--readme README.md]

With ``--page``, the table and the figures also replace that page's block between its
``<!-- benchmark-table:start`` and ``<!-- benchmark-table:end -->`` markers; with ``--readme``, the headline
table (headline.md) replaces the README's block between ``<!-- headline-results:start -->`` and
``<!-- headline-results:end -->``.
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
    parser.add_argument("--readme", type=Path, default=None, help="embed the headline table in this file")
    args = parser.parse_args()
    written = aggregate(args.results)
    table = Path(written["table"]).read_text()
    print(table)
    print(f"{written['cells']} cells; figures: " + ", ".join(str(p) for p in written["figures"]))
    if args.page:
        embed(args.page, table, [Path(p) for p in written["figures"]])
    if args.readme:
        replace_block(args.readme, "headline-results", Path(written["headline"]).read_text())


def replace_block(path: Path, marker: str, content: str) -> None:
    """Replace the text between ``<!-- {marker}:start -->`` and ``<!-- {marker}:end -->`` in ``path``."""
    text = path.read_text()
    start = text.index(f"<!-- {marker}:start -->") + len(f"<!-- {marker}:start -->")
    end = text.index(f"<!-- {marker}:end -->")
    path.write_text(f"{text[:start]}\n{content.strip()}\n{text[end:]}")
    print(f"embedded in {path}")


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
