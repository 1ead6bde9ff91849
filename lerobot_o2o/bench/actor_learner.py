"""The table of the head-to-head cells run in LeRobot's actor-learner (benchmarks/lerobot_rl_cell.py writes
``lerobot_rl/<task>/<algorithm>/seed<k>/``: eval.jsonl and summary.json), with the metrics of the main table."""

from __future__ import annotations

import json
import statistics
from pathlib import Path

from lerobot_o2o.bench.metrics import cell_metrics, read_eval_log, summarize


def actor_learner_lines(results: Path, task_titles: dict[str, str]) -> list[str]:
    rows = []
    for task, title in task_titles.items():
        for folder in sorted((Path(results) / "lerobot_rl" / task).glob("*/")):
            seeds = [
                d
                for d in sorted(folder.glob("seed*/"))
                if (d / "eval.jsonl").exists() and (d / "summary.json").exists()
            ]
            if not seeds:
                continue
            logs = [read_eval_log(d / "eval.jsonl") for d in seeds]
            budget = min(log[-1]["env_step"] for log in logs)  # seeds compared at a common step
            m = [cell_metrics([r for r in log if r["env_step"] <= budget]) for log in logs]
            runs = [json.loads((d / "summary.json").read_text()) for d in seeds]
            rows.append(
                f"| {title} | `{folder.name}` | {len(m)} | "
                f"{summarize([x.offline_end_success for x in m]).percent()} | "
                f"{summarize([x.steps_to_90 for x in m]).steps()} | "
                f"{summarize([x.final_success for x in m]).percent()} | {budget / 1000:g}k | "
                f"{statistics.median(r['actor_env_steps_per_s'] for r in runs):.1f} | "
                f"{statistics.median(r['learner_updates_per_s_median'] for r in runs):.1f} |"
            )
    if not rows:
        return []
    return [
        "",
        "LeRobot's actor-learner (`python -m lerobot.rl.learner` and this package's actor over localhost "
        "gRPC, `benchmarks/lerobot_rl_cell.py`), from state on the same 10 demos: success % at env step 0, "
        "steps to 90% and final success %, median [min–max] over seeds (metrics as above), and the medians "
        "over seeds of the actor's env steps/s and the learner's updates/s (as run: each `summary.json`).",
        "",
        "| task | algorithm | seeds | env step 0 | steps to 90% | final | budget | env steps/s | updates/s |",
        "|---|---|---|---|---|---|---|---|---|",
        *rows,
    ]
