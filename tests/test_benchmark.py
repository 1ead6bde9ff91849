"""The benchmark: cell configs, metrics on synthetic logs with known answers, the table and the plots."""

import json
import math
import shutil
from pathlib import Path

import pytest
from policy_helpers import lerobot_eval_in_process
from run_lock_helpers import held_by_another_process

from lerobot_o2o.bench.cells import compose, load_method, methods
from lerobot_o2o.bench.figures import success_curve
from lerobot_o2o.bench.metrics import cell_metrics, summarize
from lerobot_o2o.bench.report import aggregate, load_cells, table_markdown


def rows(successes, every=1000):
    return [{"env_step": i * every, "success": s} for i, s in enumerate(successes)]


def test_steps_to_90_convergence_and_final_on_a_known_curve():
    m = cell_metrics(rows([0.4, 0.2, 0.6, 0.95, 0.85, 1.0, 0.95, 1.0]))
    assert m.steps_to_90 == 3000  # the first eval at >= 90%
    # final = mean(1.0, 0.95, 1.0) = 0.9833; 0.85 at 4000 is outside the 5-point band, 5000 on are inside
    assert m.final_success == pytest.approx((1.0 + 0.95 + 1.0) / 3)
    assert m.steps_to_convergence == 5000
    assert m.offline_end_success == 0.4 and m.online_steps == 7000


def test_success_carried_over_from_the_offline_phase_is_not_zero_steps_to_90():
    m = cell_metrics(rows([0.95, 0.2, 0.5, 0.9, 1.0]))
    assert m.steps_to_90 == 3000 and m.offline_end_success == 0.95 and m.lowest_after_offline == 0.2


def test_lowest_in_transition_counts_only_evaluations_logged_in_the_transition():
    log = rows([0.95, 0.8, 0.9, 0.3, 1.0])
    for r, phase in zip(log, ["offline", "transition", "transition", "online", "online"], strict=True):
        r["phase"] = phase
    m = cell_metrics(log)
    assert m.lowest_in_transition == 0.8 and m.lowest_after_offline == 0.3
    assert cell_metrics(rows([0.95, 0.2])).lowest_in_transition is None  # no phase logged: no transition


def test_never_reaching_90_and_a_flat_curve():
    m = cell_metrics(rows([0.0, 0.1, 0.0, 0.05]))
    assert m.steps_to_90 is None
    assert m.final_success == pytest.approx(0.05)
    assert m.steps_to_convergence == 0  # every eval is within 5 points of 5%
    noisy_end = cell_metrics(rows([0.0, 0.5, 1.0, 0.6]))  # final 70%; the last eval is 10 points away
    assert noisy_end.steps_to_convergence is None


def test_summary_over_seeds_counts_never_as_infinitely_late():
    assert summarize([4000, 6000, 5000]).steps() == "5.0k [4.0k–6.0k]"
    assert summarize([4000, None, 5000]).steps() == "5.0k [4.0k–never]"
    assert summarize([None, None, 3000]).steps() == "never"
    assert math.isinf(summarize([None]).median)
    assert summarize([0.9, 1.0, 0.95]).percent() == "95 [90–100]"
    with pytest.raises(ValueError):
        summarize([])


def write_cell(root: Path, task, cell, seed, successes, transition=0):
    d = root / task / cell / f"seed{seed}"
    d.mkdir(parents=True)
    (d / "eval.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows(successes)))
    (d / "train_config.json").write_text(json.dumps({"policy": {"transition_steps": transition}}))


@pytest.mark.parametrize(
    "pair", [("PIXEL_RECIPE", "PIXEL_RECIPE_FIRST"), ("GOAL_COMMAND_RECIPE", "GOAL_COMMAND_RECIPE_FIRST")]
)
def test_the_headline_shows_each_pixel_recipe_or_its_first_version_where_only_that_ran(tmp_path, pair):
    from lerobot_o2o.bench import report

    recipe, first = (getattr(report, name) for name in pair)
    write_cell(tmp_path, "reach", recipe, 0, [0.5, 0.9, 1.0])
    write_cell(tmp_path, "reach", first, 0, [0.5, 0.6, 0.9])
    write_cell(tmp_path, "pick_and_place", first, 0, [0.0, 0.05, 0.0])
    rows = report.headline_markdown(load_cells(tmp_path)).splitlines()
    reach = [r for r in rows if r.startswith(f"| Reach | {report.method_label(recipe)} |")]
    assert reach == [r for r in rows if report.method_label(recipe) in r] and len(reach) == 1
    assert "| 1.0k |" in reach[0]  # the recipe's cell (90% at 1k), not its first version's (2k)
    assert not any(f"| Reach | {report.method_label(first)} |" in r for r in rows)
    assert any(r.startswith(f"| PickAndPlace | {report.method_label(first)} |") for r in rows)


@pytest.mark.slow
def test_aggregate_writes_the_table_with_paper_numbers_and_renders_every_figure(tmp_path):
    for seed, curve in enumerate(
        [[0.4, 0.9, 1.0, 1.0, 1.0], [0.3, 0.5, 0.9, 1.0, 1.0], [0.2, 0.1, 0.2, 0.3, 0.2]]
    ):
        write_cell(tmp_path, "reach", "o2o", seed, curve, transition=2000)
    write_cell(tmp_path, "reach", "td3_state", 0, [0.0, 0.0, 0.1, 0.0, 0.0])
    write_cell(tmp_path, "reach", "bc_td3", 0, [0.3, 0.0, 0.0, 0.0, 0.0])
    write_cell(tmp_path, "pick_and_place", "o2o", 0, [0.0, 0.1, 0.2, 0.3, 0.4])
    write_cell(tmp_path, "pick_and_place", "o2o_no_gsi", 0, [0.0, 0.0, 0.1, 0.1, 0.2])
    write_cell(tmp_path, "pick_and_place", "o2o_demo_rl_frozen_64px_hindsight", 0, [0.1, 0.2, 0.3, 0.3, 0.4])
    written = aggregate(tmp_path)
    table = (tmp_path / "table.md").read_text()
    o2o_row = next(line for line in table.splitlines() if line.startswith("| O2O with GSI | pixels"))
    # reach: steps to 90 = 1k, 2k, never -> median 2.0k; final 100, 100, 23 -> median 100; cut at 4k < 16k
    assert "2.0k [1.0k–never]" in o2o_row and "(3 seeds, cut at 4k)" in o2o_row
    assert "| O2O with GSI (paper) | pixels | 4k / 10k / 100 | 42k / 52k / 100 |" in table
    assert any(line.startswith("| TD3 -> TD3 | state") for line in table.splitlines())
    names = sorted(p.name for p in written["figures"])
    assert names == [
        "ablation_reach.png",
        "curves_pick_and_place.png",
        "curves_reach.png",
        "experiments_pick_and_place.png",
        "gsi_pick_and_place.png",
        "gsi_pick_and_place_recipe.png",
    ]
    assert all(p.stat().st_size > 5000 for p in written["figures"])
    cells = json.loads((tmp_path / "cells.json").read_text())
    assert cells["reach/o2o"]["seed0"]["steps_to_90"] == 1000


def test_the_actor_learner_cells_get_their_own_table_with_their_rates(tmp_path):
    from lerobot_o2o.bench.actor_learner import actor_learner_lines
    from lerobot_o2o.bench.report import TASK_TITLES

    for algorithm, curves in (
        ("o2o_td3", [[0.5, 0.9, 1.0], [0.4, 0.8, 0.9, 1.0]]),
        ("sac", [[0.0, 0.0, 0.1]]),
    ):
        for seed, curve in enumerate(curves):
            write_cell(tmp_path / "lerobot_rl", "pick_and_place", algorithm, seed, curve)
            summary = {"actor_env_steps_per_s": 10.0 + seed, "learner_updates_per_s_median": 12.0 - seed}
            (tmp_path / "lerobot_rl/pick_and_place" / algorithm / f"seed{seed}/summary.json").write_text(
                json.dumps(summary)
            )
    (tmp_path / "lerobot_rl/reach/o2o_td3/seed0").mkdir(parents=True)  # a cell from an older format: no
    (tmp_path / "lerobot_rl/reach/o2o_td3/seed0/summary.json").write_text("{}")  # eval.jsonl, not tabled
    rows = [r for r in actor_learner_lines(tmp_path, TASK_TITLES) if r.startswith("| ")]
    # seeds cut at their common 2k: steps to 90% 1k and 2k -> median 1.5k; final (1.0+0.9+0.5)/3, (0.4+0.8+0.9)/3
    assert (
        rows[1]
        == "| PickAndPlace | `o2o_td3` | 2 | 45 [40–50] | 1.5k [1.0k–2.0k] | 75 [70–80] | 2k | 10.5 | 11.5 |"
    )
    assert rows[2] == "| PickAndPlace | `sac` | 1 | 0 | never | 3 | 2k | 10.0 | 12.0 |"
    assert len(rows) == 3  # the header, then one row per cell
    assert actor_learner_lines(tmp_path / "nothing", TASK_TITLES) == []


def test_experiment_cells_get_their_own_table_and_figure_not_the_papers(tmp_path):
    write_cell(tmp_path, "reach", "o2o", 0, [0.1, 0.2, 0.3, 0.3, 0.3], transition=2000)
    write_cell(tmp_path, "reach", "o2o_shift2", 0, [0.0, 0.1, 0.5, 0.6, 0.7], transition=2000)
    written = aggregate(tmp_path)
    table = (tmp_path / "table.md").read_text()
    paper_part, experiments = table.split("Experiments of this project")
    assert "CURL crops within 2 px" not in paper_part and "o2o_shift2" not in paper_part
    rows = [line for line in experiments.splitlines() if line.startswith("| Reach |")]
    assert rows[0].startswith(
        "| Reach | `o2o` | pixels | cameras (paper rig) | 1 | 10 | never | 30 | 4k | reference |"
    )
    # final = mean of the last 3 evaluations: (0.5 + 0.6 + 0.7) / 3
    assert rows[1].startswith(
        "| Reach | `o2o_shift2` | pixels | cameras (paper rig) | 1 | 0 | never | 60 | 4k | O2O with GSI; the encoder"
    )
    assert sorted(p.name for p in written["figures"]) == [
        "ablation_reach.png",
        "curves_reach.png",
        "experiments_reach.png",
    ]


def test_seeds_continued_to_different_budgets_are_compared_at_their_common_budget(tmp_path):
    # seed 0 continued to 6k and reached 90% at 5k; seed 1 stopped at 3k
    write_cell(tmp_path, "reach", "o2o", 0, [0.1, 0.2, 0.3, 0.7, 0.8, 0.9, 0.9])
    write_cell(tmp_path, "reach", "o2o", 1, [0.2, 0.1, 0.4, 0.5])
    (cell,) = load_cells(tmp_path)
    row = next(line for line in table_markdown([cell]).splitlines() if line.startswith("| O2O with GSI |"))
    # at 3k: finals (0.2 + 0.3 + 0.7) / 3 = 40 and (0.1 + 0.4 + 0.5) / 3 = 33; neither seed at 90% yet
    assert "never / " in row and "/ 37 [33–40] (2 seeds, cut at 3k)" in row
    whole = cell.metrics(common_budget=False)[0]  # what cells.json keeps: each seed's whole log
    assert whole.steps_to_90 == 5000 and whole.online_steps == 6000
    steps, mean, low, high = success_curve(cell)  # the figures stop there too
    assert (
        steps == [0, 1000, 2000, 3000] and mean[-1] == pytest.approx(60) and (low[-1], high[-1]) == (50, 70)
    )


def test_table_without_cells_is_an_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="no benchmark cells"):
        aggregate(tmp_path)
    assert table_markdown(load_cells(tmp_path)).count("(paper)") == 3  # an empty table still shows the paper


@pytest.mark.parametrize("method", methods())
def test_every_method_composes_a_valid_training_config(method):
    import draccus

    import lerobot_policy_o2o  # noqa: F401
    from lerobot_o2o.rl.trainer import TrainConfig

    task = load_method(method).get("task", "reach")
    for obs in ("state", "pixels"):
        try:
            config = compose(task, method, obs)
        except ValueError as err:
            assert "only: use obs=" in str(err) and load_method(method)["obs"] != obs
            continue
        cfg = draccus.decode(TrainConfig, config)
        assert cfg.task == task
        if method == "ferm":
            assert cfg.policy.type == "ferm_sac" and not hasattr(cfg.policy, "alpha")
            assert cfg.policy.encoder_path == config["policy"].get("encoder_path")
        if method in ("td3bc_td3", "td3", "bc_td3"):
            assert cfg.policy.transition_steps == 0
        if method == "o2o_no_gsi" and obs == "pixels":
            assert cfg.policy.encoder_path == "outputs/encoders/reach_expert_no_gsi"


def test_a_trial_limited_to_one_task_refuses_another(tmp_path, monkeypatch):
    import lerobot_o2o.bench.cells as cells

    spec = {
        "label": "l",
        "about": "a",
        "obs": "pixels",
        "task": "pick_and_place",
        "docs": "d",
        "start": "recipe",
        "overrides": {"updates_per_step": 2},
    }
    (tmp_path / "one_task_trial.json").write_text(json.dumps(spec))
    monkeypatch.setattr(cells, "TRIALS", tmp_path)
    with pytest.raises(ValueError, match="runs on pick_and_place only: use task='pick_and_place'"):
        compose("reach", "one_task_trial", "pixels")
    assert compose("pick_and_place", "one_task_trial", "pixels")["updates_per_step"] == 2


def test_unknown_method_and_obs_are_refused():
    with pytest.raises(ValueError, match="unknown method 'sac2'"):
        compose("reach", "sac2")
    with pytest.raises(ValueError, match="obs='rgb'"):
        compose("reach", "o2o", "rgb")


SMOKE_ARGS = [
    "--policy.offline_steps=50",
    "--log_every=25",  # the offline progress bar's metrics line runs too
    "--eval.every=50",
    "--eval.episodes=1",  # the rows, not their success, are what is checked
    "--checkpoint_every=50",
    "--batch_size=64",
    "--policy.hidden_dims=[64,64]",  # plumbing, not learning: FERM's 1024-wide MLPs cost most of the time
]


@pytest.mark.slow
def test_every_state_method_runs_fifty_steps_end_to_end_and_aggregates(tmp_path):
    from lerobot_o2o.bench.cells import run_cell

    state_methods = ["o2o", "td3", "bc_td3", "td3bc_td3", "ferm"]
    for method in state_methods:
        out = run_cell(
            "reach",
            method,
            seed=0,
            obs="state",
            online_steps=50,
            results_root=tmp_path / "results",
            runs_root=tmp_path / "runs",
            extra_args=[*SMOKE_ARGS, "--eval.every=25", "--checkpoint_every=25"],  # (later flags win)
        )
        rows = [json.loads(line) for line in (out / "eval.jsonl").read_text().splitlines()]
        assert [r["env_step"] for r in rows] == [0, 25, 50], method
        assert not (out / "checkpoint").exists()  # results stay light; the run keeps the checkpoint
        assert (tmp_path / "runs" / "reach" / f"{method}_state" / "seed0" / "checkpoint").exists()
        saved = json.loads((out / "train_config.json").read_text())
        assert saved["seed"] == 0 and saved["online_steps"] == 50
    bc = json.loads((tmp_path / "results/reach/bc_td3_state/seed0/train_config.json").read_text())
    assert bc["policy"]["offline_objective"] == "bc" and bc["policy"]["transition_steps"] == 0
    written = aggregate(tmp_path / "results")
    assert written["cells"] == len(state_methods)
    table = (tmp_path / "results" / "table.md").read_text()
    main_rows = [line for line in table.splitlines() if "| state |" in line and "(1 seed" in line]
    handover_rows = [line for line in table.splitlines() if line.startswith("| Reach |")]
    assert len(main_rows) == len(handover_rows) == len(state_methods)


def run_tiny_pixel_cell(tmp_path, method, cameras=("global", "wrist", "goal")):
    """A 20-step Reach pixel cell of ``method`` on a tiny random-init encoder; returns its saved policy."""
    from lerobot_o2o.bench.cells import run_cell
    from lerobot_o2o.encoders.checkpoint import save_encoder
    from lerobot_o2o.encoders.config import CurlConfig
    from lerobot_o2o.encoders.model import PixelEncoder
    from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy

    curl = CurlConfig(cameras=list(cameras), num_filters=4, feature_dim=16, updates=0)  # plumbing only
    save_encoder(PixelEncoder(curl), curl, tmp_path / "encoder")
    run_cell(
        "reach",
        method,
        seed=0,
        obs="pixels",
        online_steps=20,
        results_root=tmp_path / "results",
        runs_root=tmp_path / "runs",
        extra_args=[
            f"--policy.encoder_path={tmp_path / 'encoder'}",
            "--policy.offline_steps=5",
            "--eval.every=20",
            "--eval.episodes=1",
            "--checkpoint_every=20",
            "--num_crops=1",
            "--batch_size=16",
            # in this process: spawning the env and evaluation processes would cost more than the cell
            # (tests/test_child_processes.py covers them)
            "--env_process=false",
            "--eval.background=false",
        ],
    )
    return O2OTD3Policy.from_pretrained(tmp_path / "runs" / "reach" / method / "seed0" / "policy")


@pytest.mark.slow
def test_the_no_gsi_ablation_trains_on_its_encoders_two_views(tmp_path):
    policy = run_tiny_pixel_cell(tmp_path, "o2o_no_gsi", cameras=("global", "wrist"))
    assert policy.config.camera_keys == ["observation.images.global", "observation.images.wrist"]


@pytest.mark.slow
def test_policy_eval_loads_saved_policies_with_and_without_processors(tmp_path):
    """benchmarks/policy_eval.py re-evaluates a run's final policy and its offline checkpoint on the trainer's
    eval seeds; a checkpoint saved without processors (before they were saved there) is normalised with the
    dataset's stats. A tiny random policy does not reach the goal, so equal numbers here show plumbing, not
    reproduction; that trained policies reproduce their runs' evaluations exactly is in
    benchmarks/results/reach/policy_eval/."""
    import importlib.util

    import torch

    run_tiny_pixel_cell(tmp_path, "o2o_no_gsi", cameras=("global", "wrist"))
    run = tmp_path / "runs" / "reach" / "o2o_no_gsi" / "seed0"
    rows = [json.loads(line) for line in (run / "eval.jsonl").read_text().splitlines()]
    out = tmp_path / "policy_eval.json"
    policies = [run / "offline_checkpoint" / "policy", run / "policy"]
    for kept in (run / "checkpoint" / "policy", policies[0]):  # every saved policy is a complete one
        assert (kept / "policy_preprocessor.json").is_file() and (kept / "model.safetensors").is_file()
    for old in policies[0].glob("policy_*processor*"):  # as an older checkpoint: the stats path
        old.unlink()
    script = Path(__file__).resolve().parents[1] / "benchmarks" / "policy_eval.py"
    spec = importlib.util.spec_from_file_location("policy_eval", script)  # in this process: no new start-up
    policy_eval = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(policy_eval)
    threads = torch.get_num_threads()  # (the script sets its own; this worker keeps its count)
    policy_eval.main(
        ["--episodes=1", f"--out={out}", f"--threads={threads}", "--policies", *map(str, policies)]
    )
    result = json.loads(out.read_text())["rows"]
    for path, row in zip(policies, (rows[0], rows[-1]), strict=True):
        got = result[str(path)]
        assert (got["success"], got["mean_return"]) == (row["success"], row["mean_return"])
        assert got["updates"] == row["update"]


@pytest.mark.slow
def test_the_privileged_goal_diagnostic_feeds_the_true_goal_beside_the_features(tmp_path):
    policy = run_tiny_pixel_cell(tmp_path, "o2o_privileged_goal")
    assert policy.config.state_keys == ["observation.state", "observation.environment_state"]
    assert policy.obs_dim == 16 + 10 + 6  # features + agent_pos + block/goal xyz


@pytest.mark.slow
def test_the_privileged_critic_reads_the_true_goal_and_the_actor_acts_without_it(tmp_path):
    import torch

    policy = run_tiny_pixel_cell(tmp_path, "o2o_privileged_critic")
    assert policy.config.state_keys == ["observation.state", "observation.environment_state"]
    assert policy.config.actor_state_keys == ["observation.state"]
    assert policy.obs_dim == 16 + 10 + 6 and policy.actor_obs_dim == 16 + 10
    assert policy.actor[0][0].in_features == 16 + 10  # the actor's first layer never sees the true state
    assert policy.critic.weights[0].shape[1] == 16 + 10 + 6 + 4

    images = {k: torch.rand(2, 3, 100, 100) for k in policy.config.camera_keys}
    state = torch.randn(2, 10)
    # acting needs no environment_state (lerobot-eval's default obs_type gives none) and ignores one given
    action = policy.select_action({**images, "observation.state": state})
    given = policy.select_action(
        {**images, "observation.state": state, "observation.environment_state": torch.randn(2, 6)}
    )
    torch.testing.assert_close(action, given)
    # ... while the critics do read it
    features = policy.observation_features(
        {**images, "observation.state": state, "observation.environment_state": torch.zeros(2, 6)}
    )
    moved = features.clone()
    moved[:, -6:] += 1.0
    assert not torch.allclose(policy.critic(features, action)[0], policy.critic(moved, action)[0])
    torch.testing.assert_close(policy.act(features), policy.act(moved))

    # lerobot-eval on the env's default observation (pixels and agent_pos, no true state) runs the policy
    overall = lerobot_eval_in_process(
        tmp_path / "runs" / "reach" / "o2o_privileged_critic" / "seed0" / "policy",
        "reach",
        tmp_path / "eval",
        1,
        0,
    )
    assert overall["n_episodes"] == 1


def test_the_privileged_critic_is_refused_where_it_means_nothing():
    from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config

    with pytest.raises(ValueError, match="privileged_critic is for pixel policies"):
        O2OTD3Config(privileged_critic=True)
    with pytest.raises(ValueError, match="choose one"):
        O2OTD3Config(encoder_path="enc", privileged_critic=True, privileged_environment_state=True)
    from lerobot_o2o.policies.ferm_sac.configuration_ferm_sac import FermSACConfig

    with pytest.raises(ValueError, match="o2o_td3 option"):
        FermSACConfig(encoder_path="enc", privileged_critic=True)


def test_a_cell_already_running_is_refused_with_its_holder_named(tmp_path):
    from lerobot_o2o.bench.cells import run_cell

    run_dir = tmp_path / "runs" / "reach" / "o2o_state" / "seed0"
    with held_by_another_process(run_dir) as holder:
        with pytest.raises(RuntimeError, match=rf"being written by another process \(pid {holder.pid} "):
            run_cell(
                "reach", "o2o", 0, "state", results_root=tmp_path / "results", runs_root=tmp_path / "runs"
            )
        assert (run_dir.parent / "seed0.lock").exists()  # someone else's lock is left alone


def test_a_lock_file_left_by_a_killed_run_is_taken_over(tmp_path):
    from lerobot_o2o.bench.cells import run_cell

    lock = tmp_path / "runs" / "reach" / "o2o_state" / "seed0.lock"
    lock.parent.mkdir(parents=True)
    lock.write_text('{"pid": 1, "host": "gone"}')  # a file nobody holds: its writer was killed
    with pytest.raises(ValueError, match="--extend continues a cell that has run"):  # past the lock
        run_cell("reach", "o2o", 0, "state", 2000, tmp_path / "results", tmp_path / "runs", extend=True)
    assert not lock.exists()


def test_extending_a_cell_that_never_ran_is_refused_and_leaves_no_lock(tmp_path):
    from lerobot_o2o.bench.cells import run_cell

    runs = tmp_path / "runs"
    with pytest.raises(ValueError, match="--extend continues a cell that has run"):
        run_cell(
            "reach", "o2o", 0, "state", 2000, results_root=tmp_path / "results", runs_root=runs, extend=True
        )
    assert not (runs / "reach" / "o2o_state" / "seed0.lock").exists()


def test_each_pixel_cell_says_how_the_goal_reaches_its_policy():
    from lerobot_o2o.bench.report import Cell, goal_input

    def cell(name, **policy):
        return Cell("reach", name, seeds={0: []}, configs={0: {"policy": policy}})

    assert goal_input(cell("o2o")) == "cameras (paper rig)"
    assert goal_input(cell("o2o_recon_encoder", encoder_config={"camera_rig": "workspace"})) == (
        "cameras (workspace rig)"
    )
    assert goal_input(cell("o2o_demo_rl_state")) == "xyz (state)"
    supervised = cell(
        "o2o_sim_supervised_privileged_critic",
        privileged_critic=True,
        encoder_config={"environment_state_weight": 10.0},
    )
    assert goal_input(supervised) == (
        "cameras (paper rig); critic reads true xyz (sim); encoder trained on sim xyz"
    )
    assert goal_input(cell("o2o_privileged_goal", privileged_environment_state=True)) == (
        "cameras (paper rig); actor reads true xyz (sim)"
    )
    commanded = cell("o2o_goal", goal_vector=True, encoder_config={"camera_rig": "workspace_unmarked"})
    assert goal_input(commanded) == "cameras (workspace_unmarked rig); goal xyz as a command"


def test_a_pixel_cell_keeps_its_encoders_config_and_pretraining_data_beside_its_results(tmp_path):
    from lerobot_o2o.bench.cells import ENCODER_RECORD, collect

    encoder = tmp_path / "encoder"
    encoder.mkdir()
    (encoder / "config.json").write_text(
        json.dumps({"reconstruction_weight": 1.0, "camera_rig": "workspace"})
    )
    (encoder / "metrics.json").write_text(
        json.dumps({"data": {"source": "lerobot_o2o/reach_non_expert_200"}})
    )
    pixels, state = tmp_path / "pixels_run", tmp_path / "state_run"
    for run, path in ((pixels, str(encoder)), (state, None)):
        run.mkdir()
        (run / "train_config.json").write_text(json.dumps({"policy": {"encoder_path": path}}))
    record = json.loads((collect(pixels, tmp_path / "cells" / "pixels") / ENCODER_RECORD).read_text())
    assert record["config"]["reconstruction_weight"] == 1.0 and record["config"]["camera_rig"] == "workspace"
    assert record["pretraining_data"]["source"] == "lerobot_o2o/reach_non_expert_200"
    assert not (collect(state, tmp_path / "cells" / "state") / ENCODER_RECORD).exists()


def test_a_run_made_in_another_checkout_is_collected_with_its_encoder_and_a_lost_encoder_is_refused(
    tmp_path, monkeypatch
):
    # a run's relative encoder_path is relative to the checkout it ran in (a pinned worktree, say),
    # not to where its results are collected from
    from lerobot_o2o.bench.cells import ENCODER_RECORD, collect

    checkout = tmp_path / "worktree"
    encoder = checkout / "outputs" / "encoders" / "e"
    encoder.mkdir(parents=True)
    (encoder / "config.json").write_text(json.dumps({"camera_rig": "workspace_unmarked"}))
    run = checkout / "outputs" / "benchmark" / "reach" / "cell" / "seed0"
    run.mkdir(parents=True)
    (run / "train_config.json").write_text(json.dumps({"policy": {"encoder_path": "outputs/encoders/e"}}))
    monkeypatch.chdir(tmp_path)
    record = json.loads((collect(run, tmp_path / "results" / "a") / ENCODER_RECORD).read_text())
    assert record["config"]["camera_rig"] == "workspace_unmarked"
    assert record["encoder_path"] == "outputs/encoders/e"
    shutil.rmtree(encoder)
    with pytest.raises(FileNotFoundError, match="outputs/encoders/e is not found"):
        collect(run, tmp_path / "results" / "b")
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == ["a"]  # nothing half-written


def test_table_one_shows_this_packages_pixel_recipes_beside_the_papers_methods_and_no_other_trial(tmp_path):
    from lerobot_o2o.bench.report import GOAL_COMMAND_RECIPE, PIXEL_RECIPE, table_one_cells

    write_cell(tmp_path, "reach", "o2o", 0, [0.1, 0.2, 0.3])
    write_cell(tmp_path, "reach", PIXEL_RECIPE, 0, [0.5, 0.9, 1.0])
    write_cell(tmp_path, "pick_and_place", GOAL_COMMAND_RECIPE, 0, [0.1, 0.5, 0.9])
    write_cell(tmp_path, "reach", "o2o_shift2", 0, [0.0, 0.1, 0.5])
    shown = {(c.task, c.method) for c in table_one_cells(load_cells(tmp_path))}
    assert shown == {("reach", "o2o"), ("reach", PIXEL_RECIPE), ("pick_and_place", GOAL_COMMAND_RECIPE)}
