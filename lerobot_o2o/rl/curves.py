"""The learning-curve PNG of one run, from its eval rows (``eval.jsonl``).

Top: evaluation success, the stages the evaluation episodes reached (``stage_*``: where a multi-stage task
fails), the behaviour policy's success on its online episodes (``explore_success``) and the schedule. Bottom, when the rows carry training columns: the critic's mean Q and its loss between two rows, so
a drop in success can be read against what the critic did meanwhile. Rows written before those columns existed
(a run resumed from an older checkpoint) leave gaps.

``python -m lerobot_o2o.rl.curves RUN_DIR`` redraws ``RUN_DIR/learning_curve.png`` from its ``eval.jsonl`` and
``train_config.json``.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any


def _column(rows: list[dict[str, Any]], key: str, scale: float = 1.0) -> list[float]:
    return [scale * r[key] if r.get(key) is not None else math.nan for r in rows]


def plot_learning_curve(
    rows: list[dict[str, Any]], path: Path, title: str, transition_steps: int = 0
) -> Path:
    """Write the curve of ``rows`` (eval rows, one per evaluation) to ``path``; returns ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [r["env_step"] for r in rows]
    has_training = any("train_q_mean" in r for r in rows)
    fig, axes = plt.subplots(
        2 if has_training else 1,
        1,
        figsize=(6, 5.5 if has_training else 3.5),
        sharex=True,
        squeeze=False,
        gridspec_kw={"height_ratios": [2, 1]} if has_training else None,
    )
    ax = axes[0, 0]
    ax.plot(steps, _column(rows, "success", 100), marker="o", label="success (final step)")
    ax.plot(steps, _column(rows, "success_any", 100), marker=".", lw=0.8, label="success (any step)")
    stages = [k for k in dict.fromkeys(k for r in rows for k in r) if k.startswith("stage_")]
    for key in stages:
        if key != "stage_at_goal":  # the same as success at any step
            ax.plot(steps, _column(rows, key, 100), lw=0.8, alpha=0.7, label=key.removeprefix("stage_"))
    if any("explore_success" in r for r in rows):
        # the noisy behaviour policy's finished online episodes since the previous row
        ax.plot(steps, _column(rows, "explore_success", 100), "x", label="behaviour policy success")
    ax.plot(steps, _column(rows, "bc_weight", 100), "--", label="bc_weight x100")
    ax.plot(steps, _column(rows, "exploration_scale", 100), ":", label="exploration_scale x100")
    if transition_steps:
        ax.axvspan(0, transition_steps, color="grey", alpha=0.15, label="transition")
    ax.set(ylabel="%", ylim=(-5, 105), title=title)
    ax.legend(fontsize=7, loc="center right")
    if has_training:
        q_ax = axes[1, 0]
        q_ax.plot(steps, _column(rows, "train_q_mean"), marker=".", color="tab:purple", label="mean Q")
        q_ax.set_ylabel("mean Q (since last eval)", color="tab:purple", fontsize=8)
        loss_ax = q_ax.twinx()
        loss_ax.plot(steps, _column(rows, "train_critic_loss"), marker=".", color="tab:brown", lw=0.8)
        loss_ax.set_ylabel("critic loss", color="tab:brown", fontsize=8)
        if transition_steps:
            q_ax.axvspan(0, transition_steps, color="grey", alpha=0.15)
    axes[-1, 0].set_xlabel("online env steps")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def redraw(run_dir: Path) -> Path:
    """Redraw ``run_dir/learning_curve.png`` from the run's own logs."""
    log, config = run_dir / "eval.jsonl", run_dir / "train_config.json"
    for needed in (log, config):
        if not needed.is_file():
            raise FileNotFoundError(f"{needed} not found: pass a lerobot-o2o-train output directory")
    rows = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    cfg = json.loads(config.read_text())
    policy = cfg.get("policy", {})
    title = f"{policy.get('type', 'policy')} {cfg.get('task', '')}".strip()
    return plot_learning_curve(
        rows, run_dir / "learning_curve.png", title, policy.get("transition_steps", 0) or 0
    )


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit("usage: python -m lerobot_o2o.rl.curves RUN_DIR [RUN_DIR ...]")
    for arg in sys.argv[1:]:
        print(redraw(Path(arg)))
