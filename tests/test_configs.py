"""Every shipped JSON config parses into its CLI's config class (a typo'd key fails here, not in a long run)."""

import json
from pathlib import Path

import draccus
import pytest

import lerobot_policy_o2o  # noqa: F401  (registers the LeRobot configs)

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def config_classes():
    from lerobot_o2o.rl.trainer import TrainConfig
    from lerobot_o2o.scripts.pretrain import PretrainConfig
    from lerobot_o2o.scripts.record import RecordConfig

    return {"recipes": TrainConfig, "tasks": TrainConfig, "record": RecordConfig, "pretrain": PretrainConfig}


# the flat CLI configs; configs/paper/methods/ and configs/trials/ are overrides, composed and parsed by
# tests/test_benchmark.py
CLI_CONFIGS = sorted(
    [*CONFIGS.glob("recipes/*.json"), *CONFIGS.glob("paper/tasks/*.json"), *CONFIGS.glob("data/*/*.json")]
)


def test_configs_are_the_four_kinds_and_lerobots_actor_learner():
    # recipes/ (shipped), paper/ (Table I), trials/ (experiments), data/ (record, pretrain), and lerobot_rl/
    # (the recipes under LeRobot's learner and actor): nothing else
    kinds = {p.relative_to(CONFIGS).parts[0] for p in CONFIGS.rglob("*.json")}
    assert kinds == {"recipes", "paper", "trials", "data", "lerobot_rl"}
    assert {p.parent.name for p in CONFIGS.glob("paper/*/*.json")} == {"tasks", "methods"}
    assert {p.parent.name for p in CONFIGS.glob("data/*/*.json")} == {"record", "pretrain"}
    assert not list(CONFIGS.glob("*.json")) and not list(CONFIGS.glob("paper/*.json"))


@pytest.mark.parametrize("path", CLI_CONFIGS, ids=lambda p: f"{p.parent.name}/{p.name}")
@pytest.mark.slow
def test_shipped_config_parses(path):
    classes = config_classes()
    assert path.parent.name in classes, f"no config class known for configs/{path.parent.name}/"
    cfg = draccus.parse(classes[path.parent.name], args=[f"--config_path={path}"])
    task = getattr(cfg, "task", None)
    if task is not None:
        assert task in path.stem  # configs/<kind>/<task>[_variant].json
    if path.parent.name in ("recipes", "tasks"):
        assert path.stem in (f"{task}_state", f"{task}_pixels")  # one per task x observation


def test_the_recipe_cell_is_the_recipe_file():
    # the benchmark's o2o_demo_rl cell is the shipped file itself, not a copy kept equal to it
    from lerobot_o2o.bench.cells import RECIPE, compose

    for path in CONFIGS.glob("recipes/*.json"):
        task, obs = path.stem.rsplit("_", 1)
        assert compose(task, RECIPE, obs) == json.loads(path.read_text()), path.name


def _spec(path):
    return json.loads(path.read_text())


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("trials/*.json")), ids=lambda p: p.stem)
def test_each_trial_starts_from_one_flat_config_and_names_its_docs_page(path):
    spec = _spec(path)
    assert set(spec) <= {"label", "about", "obs", "task", "docs", "start", "overrides"}, path.name
    assert spec["start"] in ("recipe", "paper") and "base" not in spec  # one level, no chain
    docs = CONFIGS.parent / spec["docs"]
    assert docs.is_file() and path.stem in docs.read_text(), (path.name, spec["docs"])


def test_paper_methods_override_the_paper_task_configs_only():
    for path in CONFIGS.glob("paper/methods/*.json"):
        spec = _spec(path)
        assert set(spec) <= {"label", "about", "obs", "overrides"}, path.name


def test_no_flat_config_is_defined_twice():
    # two recipes / paper task configs / trial resolutions that train the same thing would be one config
    # under two names; the cell folder a run lands in (output_dir) and its budget aside
    from lerobot_o2o.bench.cells import RECIPE, compose, load_method, methods

    def key(config):
        return json.dumps(
            {k: v for k, v in config.items() if k not in ("output_dir", "online_steps")}, sort_keys=True
        )

    seen: dict[str, str] = {}
    for path in [*CONFIGS.glob("recipes/*.json"), *CONFIGS.glob("paper/tasks/*.json")]:
        assert key(_spec(path)) not in seen, (path.name, seen.get(key(_spec(path))))
        seen[key(_spec(path))] = path.name
    aliases = {"o2o"}  # the paper's method is its task config: o2o.json carries the label the table shows
    aliases |= {
        m
        for m in methods()
        if m != RECIPE and load_method(m).get("start") == "recipe" and not load_method(m)["overrides"]
    }
    assert aliases <= {
        "o2o",
        "o2o_demo_rl_frozen_64px_hindsight_utd2",
    }  # the Reach pixel recipe's committed cell
    for method in sorted(set(methods()) - aliases - {RECIPE}):
        for task in ("reach", "push", "pick_and_place"):
            for obs in ("state", "pixels"):
                try:
                    config = compose(task, method, obs)
                except ValueError:
                    continue
                if (method, task, obs) in PROMOTED:  # the recipe, under the name its cells ran as
                    assert seen.get(key(config)) == PROMOTED[method, task, obs]
                    continue
                assert key(config) not in seen, (method, task, obs, seen.get(key(config)))


# trials whose resolution for one task became that task's recipe: their committed cells are the recipe's
PROMOTED = {("o2o_demo_rl_goal_vector_64px_utd2", "pick_and_place", "pixels"): "pick_and_place_pixels.json"}


@pytest.mark.parametrize(
    "recipe, cell",
    [
        ("reach_state", "reach/o2o_demo_rl_state"),
        ("push_state", "push/o2o_demo_rl_state"),
        ("pick_and_place_state", "pick_and_place/o2o_demo_rl_state"),
        ("reach_pixels", "reach/o2o_demo_rl_frozen_64px_hindsight_utd2"),
        ("pick_and_place_pixels", "pick_and_place/o2o_demo_rl_goal_vector_64px_utd2"),
    ],
)
def test_each_shipped_recipe_resolves_to_what_its_committed_cells_ran(recipe, cell):
    # every field the recipe sets has the value each committed seed of its cell resolved and ran with
    _assert_cells_ran(json.loads((CONFIGS / "recipes" / f"{recipe}.json").read_text()), cell)


@pytest.mark.parametrize("task, trial", [("pick_and_place", "o2o_demo_rl_goal_vector_64px_utd2")])
def test_a_trial_resolves_to_what_its_committed_cells_ran(task, trial):
    # a trial file rewritten (here: from the recipe's start to the paper's, so that it runs on Push too)
    # still resolves, on the tasks its cells ran, to what they ran
    from lerobot_o2o.bench.cells import compose

    _assert_cells_ran(compose(task, trial, "pixels"), f"{task}/{trial}")


def _assert_cells_ran(config: dict, cell: str) -> None:
    seeds = sorted((CONFIGS.parent / "benchmarks" / "results" / cell).glob("seed*/train_config.json"))
    assert seeds, cell
    for path in seeds:
        ran = json.loads(path.read_text())
        for section in ("policy", "dataset", "eval"):
            differs = {
                k for k, v in config.get(section, {}).items() if k != "device" and ran[section].get(k) != v
            }
            assert not differs, (path.parent.name, section, differs)
        top = {k for k, v in config.items() if not isinstance(v, dict)} - {
            "output_dir",
            "online_steps",
            "seed",
            "torch_threads",  # the machine's CPU threads (0 = auto), not the method
        }
        assert {k for k in top if ran.get(k) != config[k]} == set(), path.parent.name


# what lerobot.rl cannot take from a recipe, or takes under its own name
LEROBOT_RL_ONLY = {"type", "device", "push_to_hub", "online_steps", "online_buffer_capacity"}
LEROBOT_RL_ONLY |= {"offline_buffer_capacity", "actor_learner_config", "encoder_path", "max_steps_ahead"}


@pytest.mark.parametrize("task", ["reach", "push", "pick_and_place"])
def test_each_lerobot_rl_config_is_its_state_recipe(task):
    recipe = json.loads((CONFIGS / "recipes" / f"{task}_state.json").read_text())
    rl = json.loads((CONFIGS / "lerobot_rl" / f"{task}.json").read_text())
    same = {k: v for k, v in recipe["policy"].items() if k not in LEROBOT_RL_ONLY}
    assert {k: rl["policy"][k] for k in same} == same
    assert set(rl["policy"]) - set(recipe["policy"]) <= LEROBOT_RL_ONLY
    assert (rl["policy"]["type"], rl["algorithm"]) == ("o2o_td3_rl", {"type": "o2o_td3", "task": task})
    assert rl["policy"]["online_steps"] == recipe["online_steps"] and rl["batch_size"] == recipe["batch_size"]
    assert rl["online_ratio"] == pytest.approx(1 - recipe["demo_ratio"])
    assert rl["dataset"]["repo_id"] == recipe["dataset"]["repo_id"] and rl["env"]["task"] == task
