"""The learning-curve PNG: a second panel for the critic when the rows carry training columns."""

import json

import pytest
from PIL import Image

from lerobot_o2o.rl.curves import plot_learning_curve, redraw

OLD_ROWS = [  # written before the training columns existed
    {"env_step": 0, "success": 0.2, "success_any": 0.4, "bc_weight": 1.0, "exploration_scale": 0.0},
    {"env_step": 1000, "success": 0.0, "success_any": 0.1, "bc_weight": 0.5, "exploration_scale": 0.5},
]
NEW_ROWS = [
    {"env_step": 2000, "success": 0.3, "success_any": 0.5, "bc_weight": 0.0, "exploration_scale": 1.0,
     "train_q_mean": -6.5, "train_critic_loss": 1.3, "explore_episodes": 20, "explore_success": 0.65},
]  # fmt: skip


def test_curve_has_one_panel_without_training_columns_and_two_with_them(tmp_path):
    one = plot_learning_curve(OLD_ROWS, tmp_path / "old.png", "o2o_td3 reach", transition_steps=2000)
    # a run resumed across the change: old rows leave gaps, nothing raises
    two = plot_learning_curve(OLD_ROWS + NEW_ROWS, tmp_path / "mixed.png", "o2o_td3 reach", 2000)
    w1, h1 = Image.open(one).size
    w2, h2 = Image.open(two).size
    assert w1 == w2 and h2 > 1.4 * h1  # the critic's panel below the success panel


def test_redraw_reads_the_run_directory_and_names_what_is_missing(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"eval\.jsonl not found"):
        redraw(tmp_path)
    (tmp_path / "eval.jsonl").write_text("".join(json.dumps(r) + "\n" for r in OLD_ROWS + NEW_ROWS))
    (tmp_path / "train_config.json").write_text(
        json.dumps({"task": "reach", "policy": {"type": "o2o_td3", "transition_steps": 2000}})
    )
    assert redraw(tmp_path) == tmp_path / "learning_curve.png"
    assert Image.open(tmp_path / "learning_curve.png").size[1] > 600
