"""One benchmark cell = one ``lerobot-o2o-train`` run of a method on a task with a seed.

A cell's config is one flat file with at most one set of overrides on top:

- ``o2o_demo_rl``, the shipped recipe, is ``configs/recipes/<task>_<obs>.json`` as it stands;
- a method of the paper (``configs/paper/methods/<method>.json``) overrides the paper's O2O-TD3 on the task
  (``configs/paper/tasks/<task>_<obs>.json``: the task, its dataset and budget, the paper's settings);
- a trial (``configs/trials/<trial>.json``, an experiment of this project with the docs page it answers)
  overrides the one its ``"start"`` names: ``"recipe"`` or ``"paper"``.

``<obs>`` is ``state`` or ``pixels``; ``{task}`` in an override is the task's name. The run lives in
``outputs/benchmark/<task>/<cell>/seed<k>/`` (checkpoints: a killed cell resumes when run again); when it
ends, its light results (eval log, resolved config, summary, curve) are copied to
``benchmarks/results/<task>/<cell>/seed<k>/``, where ``<cell>`` is the method, with ``_state`` appended for
state observations.
"""

from __future__ import annotations

import copy
import json
import logging
import shutil
from pathlib import Path
from typing import Any

from lerobot_o2o.errors import ConfigError
from lerobot_o2o.utils.io import partial_path, replace_dir, write_json
from lerobot_o2o.utils.run_lock import run_lock

log = logging.getLogger(__name__)

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "configs"
RECIPES = CONFIGS / "recipes"  # the shipped recipes, flat: <task>_<obs>.json
PAPER_TASKS = CONFIGS / "paper" / "tasks"  # the paper's O2O-TD3 on each task, flat: <task>_<obs>.json
PAPER_METHODS = CONFIGS / "paper" / "methods"  # Table I's methods and the paper's ablations
TRIALS = CONFIGS / "trials"  # this project's experiments, each naming the docs page it answers
STARTS = {"recipe": RECIPES, "paper": PAPER_TASKS}  # what a method's overrides apply to
RECIPE = "o2o_demo_rl"  # the benchmark's name for the shipped recipes' cells
RECIPE_SPEC = {
    "label": "O2O + HER, IBRL, Q-filter (the shipped recipe)",
    "about": "the shipped recipe, configs/recipes/<task>_<obs>.json as it stands (docs/method.md)",
    "start": "recipe",
    "overrides": {},
}
RESULT_FILES = (
    "eval.csv",
    "eval.jsonl",
    "train_config.json",
    "provenance.json",
    "summary.json",
    "learning_curve.png",
)
# The policy fields a method that switches policy type keeps from the task config.
SHARED_POLICY_FIELDS = (
    "encoder_path",
    "device",
    "use_agent_pos",
    "finetune_encoder",
    "frozen_conv_layers",
    "encoder_tau",
    "achieved_goal",
)


def methods() -> list[str]:
    return sorted([RECIPE, *(p.stem for folder in (PAPER_METHODS, TRIALS) for p in folder.glob("*.json"))])


def load_method(method: str) -> dict[str, Any]:
    """A method's spec (label, about, start, overrides, the obs and task it is limited to if any); ``"experiment"``
    says whether it is a trial (kept out of the paper's table)."""
    if method == RECIPE:
        return {**RECIPE_SPEC, "experiment": False}
    for folder in (PAPER_METHODS, TRIALS):
        path = folder / f"{method}.json"
        if path.exists():
            return {"start": "paper", **json.loads(path.read_text()), "experiment": folder == TRIALS}
    raise ConfigError(
        f"unknown method {method!r}: choose one of {methods()} (files in {PAPER_METHODS} and {TRIALS})"
    )


def cell_name(method: str, obs: str) -> str:
    return method if obs == "pixels" else f"{method}_state"


def _merge(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            if key == "policy" and value.get("type", out[key].get("type")) != out[key].get("type"):
                # another policy type: keep only the observation fields both types share
                out[key] = {k: out[key][k] for k in SHARED_POLICY_FIELDS if k in out[key]}
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def start_config(start: str, task: str, obs: str) -> dict[str, Any]:
    """The flat config a method's overrides apply to: the shipped recipe or the paper's task config."""
    if start not in STARTS:
        raise ConfigError(f'"start": {start!r}: use one of {sorted(STARTS)}')
    path = STARTS[start] / f"{task}_{obs}.json"
    if not path.exists():
        have = sorted(p.stem for p in STARTS[start].glob("*.json"))
        raise ConfigError(f"no {start} config for {task} from {obs} ({path}): there are {have}")
    return json.loads(path.read_text())


def compose(task: str, method: str, obs: str = "state") -> dict[str, Any]:
    """The training config of a cell: its start config with the method's overrides."""
    if obs not in ("state", "pixels"):
        raise ConfigError(f"obs={obs!r}: use 'state' or 'pixels'")
    spec = load_method(method)
    if spec.get("obs", obs) != obs:
        raise ConfigError(f"method {method!r} runs from {spec['obs']} only: use obs={spec['obs']!r}")
    if spec.get("task", task) != task:
        raise ConfigError(f"method {method!r} runs on {spec['task']} only: use task={spec['task']!r}")
    overrides = json.loads(json.dumps(spec["overrides"]).replace("{task}", task))
    return _merge(start_config(spec["start"], task, obs), overrides)


def run_cell(
    task: str,
    method: str,
    seed: int,
    obs: str = "state",
    online_steps: int | None = None,
    results_root: Path = ROOT / "benchmarks" / "results",
    runs_root: Path = ROOT / "outputs" / "benchmark",
    extra_args: list[str] | None = None,
    extend: bool = False,
) -> Path:
    """Run (or resume) one cell and copy its results into ``results_root``; returns the results folder.

    ``extend``: continue a finished cell to a larger ``online_steps`` (lerobot-o2o-train ``--extend``)."""
    cell = cell_name(method, obs)
    run_dir = Path(runs_root) / task / cell / f"seed{seed}"
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    with run_lock(run_dir):  # one process per cell: two would resume and overwrite the same run
        return _run_locked(
            task, method, cell, seed, obs, online_steps, run_dir, results_root, extra_args, extend
        )


def _run_locked(
    task, method, cell, seed, obs, online_steps, run_dir: Path, results_root, extra_args, extend
) -> Path:
    import draccus

    from lerobot_o2o.rl.trainer import TrainConfig, train
    from lerobot_o2o.utils import field_help

    config = compose(task, method, obs)
    if online_steps is not None:
        config["online_steps"] = online_steps
    config["seed"] = seed
    config["output_dir"] = str(run_dir)
    resume = (run_dir / "checkpoint" / "trainer_state.pt").exists()
    if extend and not (resume and online_steps):
        raise ConfigError(
            f"--extend continues a cell that has run: {run_dir} has no checkpoint, or no --online_steps was "
            "given (the new, larger budget)"
        )
    if run_dir.exists() and not resume:
        shutil.rmtree(run_dir)  # started but killed before its first checkpoint: nothing to keep
    config_path = run_dir.parent / f"seed{seed}.config.json"  # beside the run (train() wants run_dir empty)
    write_json(config_path, config)
    flags = ["--extend=true"] if extend else ["--resume=true"] if resume else []
    args = [f"--config_path={config_path}", *flags, *(extra_args or [])]
    field_help.install()
    cfg = draccus.parse(TrainConfig, args=args)
    log.info(
        "cell %s/%s/seed%d (%s) -> %s%s", task, cell, seed, obs, run_dir, " (resuming)" if resume else ""
    )
    train(cfg)
    return collect(run_dir, Path(results_root) / task / cell / f"seed{seed}")


def collect(run_dir: Path, dest: Path) -> Path:
    """Copy a run's light results (no checkpoint, no policy weights) to ``dest``, atomically."""
    encoder = encoder_record(run_dir)  # first: a missing encoder leaves nothing half-written
    tmp = partial_path(dest)
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for name in RESULT_FILES:
        if (run_dir / name).exists():
            shutil.copy2(run_dir / name, tmp / name)
    if encoder is not None:
        write_json(tmp / ENCODER_RECORD, encoder)
    replace_dir(tmp, dest)
    return dest


ENCODER_RECORD = "encoder_config.json"


def encoder_record(run_dir: Path) -> dict[str, Any] | None:
    """A pixel cell's encoder as pretrained: its config (objectives and their weights, cameras, rig) and the
    data it saw, so a reader can check which labels it used; None for a run without an encoder."""
    config_file = run_dir / "train_config.json"
    config = json.loads(config_file.read_text()) if config_file.exists() else {}
    path = config.get("policy", {}).get("encoder_path")
    if not path:
        return None
    folder = _encoder_folder(Path(path), run_dir.absolute())
    if folder is None:
        raise FileNotFoundError(
            f"{run_dir}: its encoder {path} is not found from {Path.cwd()} nor from the folders above the run; "
            "collect from the checkout the run ran in"
        )
    metrics = folder / "metrics.json"
    return {
        "encoder_path": path,
        "config": json.loads((folder / "config.json").read_text()),
        "pretraining_data": json.loads(metrics.read_text()).get("data", {}) if metrics.exists() else {},
    }


def _encoder_folder(path: Path, run_dir: Path) -> Path | None:
    """A run's relative ``encoder_path`` is relative to the checkout it ran in, which holds its output dir
    (``outputs/...``): look there too, so a run made in another worktree is collected from this one."""
    candidates = [path] if path.is_absolute() else [base / path for base in (Path.cwd(), *run_dir.parents)]
    return next((folder for folder in candidates if (folder / "config.json").exists()), None)
