"""The training columns of the eval log: means since the last row, and a CSV that takes rows of any keys."""

import csv

import pytest

from lerobot_o2o.rl.evaluations import write_eval_log
from lerobot_o2o.rl.train_stats import TrainStats


def test_train_stats_average_each_metric_over_the_updates_that_reported_it_then_restart():
    stats = TrainStats()
    stats.add_update({"critic_loss": 1.0, "q_mean": -2.0, "bc_weight": 0.5})
    stats.add_update({"critic_loss": 3.0, "q_mean": -4.0, "lambda": 0.15, "bc_weight": 0.5})
    stats.add_episode(True)
    stats.add_episode(False)
    row = stats.row()
    assert row == {
        "train_critic_loss": 2.0,
        "train_q_mean": -3.0,
        "train_lambda": pytest.approx(0.15),  # one actor update in the window: its own mean
        "explore_episodes": 2,
        "explore_success": 0.5,
    }
    # the schedule's bc_weight is a column already; the next window starts empty
    assert stats.row() == {"explore_episodes": 0}


def test_the_behaviour_policys_reports_are_averaged_per_env_step_and_survive_a_checkpoint():
    stats = TrainStats()
    for share in (1.0, 0.0, 0.0, 1.0):
        stats.add_behaviour({"rl_share": share})
    stats.add_behaviour({})  # a policy with nothing to report
    resumed = TrainStats()
    resumed.load_state_dict(stats.state_dict())
    assert resumed.row() == {"explore_rl_share": 0.5, "explore_episodes": 0}
    resumed.load_state_dict({"sums": {}, "counts": {}, "episodes": []})  # a checkpoint from before them
    assert resumed.row() == {"explore_episodes": 0}


def test_eval_csv_has_every_rows_columns_when_rows_differ(tmp_path):
    # a run resumed from a checkpoint written before the training columns existed
    rows = [{"env_step": 0, "success": 0.2}, {"env_step": 1000, "success": 0.5, "train_q_mean": -3.0}]
    write_eval_log(tmp_path, rows)
    with open(tmp_path / "eval.csv") as f:
        read = list(csv.DictReader(f))
    assert read[0] == {"env_step": "0", "success": "0.2", "train_q_mean": ""}
    assert read[1]["train_q_mean"] == "-3.0"
