"""The trained policies shipped in models/: complete LeRobot policies that LeRobot's own lerobot-eval runs as
they are, each with a model card and the evaluation it was shipped with (>= 90% success)."""

import json
from pathlib import Path

import pytest
from policy_helpers import lerobot_eval_in_process

from lerobot_o2o.envs.configs import lerobot_env_args

MODELS = sorted(p for p in (Path(__file__).resolve().parents[1] / "models").glob("*/") if p.is_dir())
TASKS = ("reach", "push", "pick_and_place")


def test_every_task_has_a_shipped_policy():
    shipped = {json.loads((m / "train_config.json").read_text())["task"] for m in MODELS}
    assert shipped >= {"pick_and_place"}, shipped  # the multi-stage task at least
    assert shipped <= set(TASKS)


@pytest.mark.parametrize("model", MODELS, ids=lambda p: p.name)
@pytest.mark.slow
def test_a_shipped_policy_runs_in_lerobot_eval_and_succeeds(model, tmp_path):
    config = json.loads((model / "config.json").read_text())
    shipped = json.loads((model / "eval.json").read_text())
    assert config["type"] == "o2o_td3" and (model / "README.md").read_text().startswith(
        "---\nlibrary_name: lerobot"
    )
    assert shipped["trainer_eval"]["success"] >= 0.9 and shipped["trainer_eval"]["episodes"] >= 100
    task = json.loads((model / "train_config.json").read_text())["task"]
    flags = lerobot_env_args(config)
    overall = lerobot_eval_in_process(model, task, tmp_path, 3, 100_000, *flags)
    assert overall["n_episodes"] == 3 and overall["pc_success"] >= 66  # 2 of 3 at least (99% on 100)


@pytest.mark.slow
def test_the_readmes_python_example_runs_a_shipped_policy():
    # the README's "load it in Python" block, exactly as a user would paste it
    import re
    import subprocess
    import sys

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", readme, re.S).group(1)
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=Path(__file__).parents[1],
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "success: True" in proc.stdout


@pytest.mark.parametrize("model", MODELS, ids=lambda p: p.name)
def test_a_shipped_policy_was_trained_with_the_shipped_recipe_and_its_card_says_so(model):
    trained = json.loads((model / "train_config.json").read_text())
    recipes = Path(__file__).resolve().parents[1] / "configs" / "recipes"
    pixels = trained["policy"].get("encoder_path") is not None  # the label-free pixel recipe
    recipe = json.loads((recipes / f"{trained['task']}_{'pixels' if pixels else 'state'}.json").read_text())
    differs = {
        k for k, v in recipe["policy"].items() if k != "device" and trained["policy"].get(k) != v
    }  # ("auto" resolves to the run's device)
    assert not differs, differs
    utd = recipe.get("updates_per_step", 1)
    assert trained["updates_per_step"] == utd
    card = (model / "README.md").read_text()
    assert "(IBRL)" in card
    command = bool(trained["policy"].get("goal_vector"))  # else, from pixels, the goal is seen by the cameras
    assert ("hindsight goals (HER)" in card) == (not pixels or command)  # HER needs the goal as a vector
    assert ("as a command vector" in card) == command and ("only through the cameras" in card) == (
        pixels and not command
    )
    assert (f"online env steps ({utd} updates each)" in card) == (utd > 1)


def test_lerobot_eval_flags_give_each_policy_the_inputs_it_was_trained_on():
    root = Path(__file__).resolve().parents[1]
    state = json.loads((root / "models" / "pick_and_place_state" / "config.json").read_text())
    assert lerobot_env_args(state) == ("--env.obs_type=state",)
    pixels = json.loads((root / "models" / "reach_pixels" / "config.json").read_text())
    assert lerobot_env_args(pixels) == (
        "--env.obs_type=pixels_agent_pos",
        "--env.cameras=[global,wrist,goal]",
        "--env.image_size=64",
        "--env.camera_rig=workspace",
    )
    # the goal as a command: two views without a goal marker, and the goal columns of the true state
    run = root / "benchmarks/results/pick_and_place/o2o_demo_rl_goal_vector_64px/seed0/train_config.json"
    command = json.loads(run.read_text())["policy"]
    assert lerobot_env_args(command) == (
        "--env.obs_type=pixels_agent_pos_env_state",
        "--env.cameras=[global,wrist]",
        "--env.image_size=64",
        "--env.camera_rig=workspace_unmarked",
    )
    card = (root / "models" / "reach_pixels" / "README.md").read_text()
    assert "'--env.cameras=[global,wrist,goal]' --env.image_size=64" in card  # quoted for the shell


def test_the_shipped_encoder_is_the_pixel_recipes_label_free_encoder_and_the_quick_start_reads_it():
    from lerobot_o2o.encoders import FrozenEncoder
    from lerobot_o2o.scripts.quickstart import ROOT, QuickstartConfig

    cfg = QuickstartConfig()
    folder = ROOT / cfg.pixel_encoder
    encoder = FrozenEncoder.from_pretrained(folder)
    recipe = json.loads((ROOT / cfg.pixel_config).read_text())
    made = json.loads((folder / "train_config.json").read_text())
    # what the recipe's own encoder is pretrained by, and the views its demos are recorded with
    pretrain = json.loads((ROOT / "configs/data/pretrain/reach_64_hindsight.json").read_text())
    assert made["curl"] | pretrain["curl"] == made["curl"]
    assert Path(made["output_dir"]).name == Path(recipe["policy"]["encoder_path"]).name
    demos = json.loads((ROOT / cfg.pixel_demos).read_text())
    assert (encoder.cameras, encoder.config.image_size) == (demos["cameras"], demos["image_size"])
    assert Path(demos["dataset"]["root"]) == Path(recipe["dataset"]["root"])
    # no simulator label: the head that regresses the simulator's state was off
    assert encoder.config.environment_state_weight == 0
    assert json.loads((folder / "provenance.json").read_text())["git_commit"]
    assert (ROOT / cfg.state_config).is_file()


def test_the_model_card_says_how_the_goal_reaches_the_policy():
    from lerobot_o2o.rl.model_card import goal_setting

    views = {f"observation.images.{c}": {} for c in ("global", "wrist")}
    assert "state input" in goal_setting({"encoder_path": None})
    assert "command vector" in goal_setting(
        {"encoder_path": "e", "goal_vector": True, "input_features": views}
    )
    assert goal_setting({"encoder_path": "e", "input_features": views}).endswith(
        "(the goal drawn in the scene)."
    )
    views["observation.images.goal"] = {}
    assert "the goal-aware view and" in goal_setting({"encoder_path": "e", "input_features": views})
