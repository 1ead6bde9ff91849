"""Every shipped JSON config parses into its CLI's config class (a typo'd key fails here, not in a long run)."""

from pathlib import Path

import draccus
import pytest

import lerobot_policy_o2o  # noqa: F401  (registers the LeRobot configs)

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def config_classes():
    from lerobot_o2o.rl.trainer import TrainConfig
    from lerobot_o2o.scripts.pretrain import PretrainConfig
    from lerobot_o2o.scripts.record import RecordConfig

    return {"record": RecordConfig, "o2o": TrainConfig, "base": TrainConfig, "pretrain": PretrainConfig}


# configs/methods/ and configs/experiments/ are overrides, not CLI configs: tests/test_benchmark.py composes and parses each of them.
CLI_CONFIGS = sorted(p for p in CONFIGS.glob("*/*.json") if p.parent.name not in ("methods", "experiments"))


@pytest.mark.parametrize("path", CLI_CONFIGS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_shipped_config_parses(path):
    classes = config_classes()
    assert path.parent.name in classes, f"no config class known for configs/{path.parent.name}/"
    cfg = draccus.parse(classes[path.parent.name], args=[f"--config_path={path}"])
    task = getattr(cfg, "task", None)
    if task is not None:
        assert task in path.stem  # configs/<kind>/<task>[_variant].json


RECIPE = "o2o_demo_rl"  # the method the shipped state-mode training configs are


@pytest.mark.parametrize("task", ["reach", "push", "pick_and_place"])
def test_the_training_configs_are_the_benchmark_cells(task):
    # what a user trains with (configs/o2o/) is exactly what the benchmark cells ran: the shipped recipe on
    # true state, the paper's method on pixels (configs/base/ + the method's overrides)
    import json

    from lerobot_o2o.bench.cells import compose

    for name, method, obs in ((f"{task}_state", RECIPE, "state"), (task, "o2o", "pixels")):
        shipped = json.loads((CONFIGS / "o2o" / f"{name}.json").read_text())
        cell = compose(task, method, obs)
        differs = {k for k in set(shipped) | set(cell) if shipped.get(k) != cell.get(k)}
        assert differs <= {"output_dir", "online_steps"}, (name, differs)


def test_the_label_free_pixel_recipe_is_its_benchmark_cell():
    # configs/o2o/reach_hindsight.json: Reach from pixels on frozen features pretrained with hindsight goals
    import json

    from lerobot_o2o.bench.cells import compose

    shipped = json.loads((CONFIGS / "o2o" / "reach_hindsight.json").read_text())
    cell = compose("reach", "o2o_demo_rl_frozen_64px_hindsight_utd2", "pixels")
    assert {k for k in set(shipped) | set(cell) if shipped.get(k) != cell.get(k)} == {"output_dir"}
    assert shipped["policy"]["finetune_encoder"] is False


@pytest.mark.parametrize(
    "recipe, cell",
    [
        ("reach_state", "reach/o2o_demo_rl_state"),
        ("push_state", "push/o2o_demo_rl_state"),
        ("pick_and_place_state", "pick_and_place/o2o_demo_rl_state"),
        ("reach_hindsight", "reach/o2o_demo_rl_frozen_64px_hindsight_utd2"),
    ],
)
def test_each_shipped_recipe_resolves_to_what_its_committed_cells_ran(recipe, cell):
    # every field the recipe sets has the value each committed seed of its cell resolved and ran with
    import json

    shipped = json.loads((CONFIGS / "o2o" / f"{recipe}.json").read_text())
    seeds = sorted((CONFIGS.parent / "benchmarks" / "results" / cell).glob("seed*/train_config.json"))
    assert seeds, cell
    for path in seeds:
        ran = json.loads(path.read_text())
        for section in ("policy", "dataset", "eval"):
            differs = {
                k for k, v in shipped.get(section, {}).items() if k != "device" and ran[section].get(k) != v
            }
            assert not differs, (path.parent.name, section, differs)
        top = {k for k, v in shipped.items() if not isinstance(v, dict)} - {
            "output_dir",
            "online_steps",
            "seed",
            "torch_threads",  # the machine's CPU threads (0 = auto), not the method
        }
        assert {k for k in top if ran.get(k) != shipped[k]} == set(), path.parent.name
