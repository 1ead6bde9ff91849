"""Aggregate whatever benchmark cells exist into the paper's Table I layout and its figures.

Reads ``<results>/<task>/<cell>/seed<k>/eval.jsonl`` (+ ``train_config.json``) and writes into ``<results>``:
``table.md`` (steps to 90% / steps to convergence / final success, median [range] over seeds, the paper's
numbers beside), ``curves_<task>.png`` (mean and min-max over seeds, every cell of the task),
``ablation_reach.png`` (TD3, BC->TD3, TD3+BC->TD3, O2O with the transition window) and
``gsi_pick_and_place.png`` (GSI x expert/non-expert encoder), and ``cells.json`` (every cell's metrics).
Methods in ``configs/trials/`` (probes of this project, not the paper's methods) stay out of
the paper's table and figures: they get their own table beside the O2O cells they vary, and
``experiments_<task>.png``.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from lerobot_o2o.bench.actor_learner import actor_learner_lines
from lerobot_o2o.bench.cells import cell_name, load_method
from lerobot_o2o.bench.metrics import CellMetrics, cell_metrics, read_eval_log, summarize
from lerobot_o2o.utils.io import write_json

TASKS = ("reach", "pick_and_place", "push")
TASK_TITLES = {"reach": "Reach", "pick_and_place": "PickAndPlace", "push": "Push"}
# PAPER.md, Table I: (steps to 90%, steps to convergence, final success %); None = never.
PAPER_TABLE = {
    "FERM": {"reach": (7e3, 16e3, 100), "pick_and_place": (93e3, 100e3, 100), "push": (None, 200e3, 63)},
    "O2O without GSI": {
        "reach": (5e3, 12e3, 100),
        "pick_and_place": (81e3, 88e3, 96),
        "push": (90e3, 100e3, 88),
    },
    "O2O with GSI": {
        "reach": (4e3, 10e3, 100),
        "pick_and_place": (42e3, 52e3, 100),
        "push": (97e3, 110e3, 91),
    },
}
# The largest step count the paper's table reports per task: what "the paper's budget" means here.
PAPER_BUDGET = {"reach": 16_000, "pick_and_place": 100_000, "push": 200_000}
METHOD_ORDER = (
    "ferm",
    "td3",
    "bc_td3",
    "td3bc_td3",
    "o2o_nonexpert_no_gsi",
    "o2o_nonexpert",
    "o2o_no_gsi",
    "o2o_paper",
    "o2o_warmup",
    "o2o",
)
ABLATION = ("td3", "bc_td3", "td3bc_td3", "o2o_paper", "o2o_warmup", "o2o")
GSI_FIGURE = ("o2o", "o2o_no_gsi", "o2o_nonexpert", "o2o_nonexpert_no_gsi")
# The same figure for the label-free pixel recipe (the goal seen only through the cameras, so no HER).
GSI_RECIPE_FIGURE = {
    "o2o_demo_rl_frozen_64px_hindsight_expert": "expert encoder, with GSI",
    "o2o_demo_rl_frozen_64px_hindsight_expert_no_gsi": "expert encoder, without GSI",
    "o2o_demo_rl_frozen_64px_hindsight": "non-expert encoder, with GSI",
    "o2o_demo_rl_frozen_64px_hindsight_no_gsi": "non-expert encoder, without GSI",
}


@dataclass
class Cell:
    task: str
    cell: str  # method, with "_state" for state observations
    seeds: dict[int, list[dict[str, Any]]] = field(default_factory=dict)  # seed -> eval rows
    configs: dict[int, dict[str, Any]] = field(default_factory=dict)  # seed -> resolved train config

    @property
    def method(self) -> str:
        return self.cell.removesuffix("_state")

    @property
    def obs(self) -> str:
        return "state" if self.cell.endswith("_state") else "pixels"

    @property
    def policy(self) -> dict[str, Any]:
        """The policy section of its first seed's resolved config ({} when it has none)."""
        return next(iter(self.configs.values()), {}).get("policy", {})

    @property
    def budget(self) -> int:
        """The online env steps every seed reached (a seed continued further is read up to here)."""
        return min(rows[-1]["env_step"] for rows in self.seeds.values())

    def seed_rows(self, common_budget: bool = True) -> dict[int, list[dict[str, Any]]]:
        """Each seed's eval rows. ``common_budget``: cut at :attr:`budget`, so that seeds continued to
        different budgets are compared at the same step (a median over a 16k and a 10k run means neither)."""
        budget = self.budget if common_budget else math.inf
        return {s: [r for r in rows if r["env_step"] <= budget] for s, rows in sorted(self.seeds.items())}

    def metrics(self, common_budget: bool = True) -> dict[int, CellMetrics]:
        """Per seed, over :meth:`seed_rows`."""
        return {s: cell_metrics(rows) for s, rows in self.seed_rows(common_budget).items()}


def load_cells(results: Path) -> list[Cell]:
    cells = []
    for task in TASKS:
        for cell_dir in sorted((Path(results) / task).glob("*/")):
            cell = Cell(task, cell_dir.name)
            for seed_dir in sorted(cell_dir.glob("seed*/")):
                if (seed_dir / "eval.jsonl").exists():
                    seed = int(seed_dir.name.removeprefix("seed"))
                    cell.seeds[seed] = read_eval_log(seed_dir / "eval.jsonl")
                    cfg = seed_dir / "train_config.json"
                    cell.configs[seed] = json.loads(cfg.read_text()) if cfg.exists() else {}
            if cell.seeds:
                cells.append(cell)
    return cells


def method_label(method: str, obs: str = "pixels") -> str:
    try:
        label = load_method(method)["label"]
    except ValueError:
        return method
    return label.replace(" with GSI", "") if obs == "state" else label  # no cameras in the state mode


def is_experiment(method: str) -> bool:
    try:
        return bool(load_method(method).get("experiment", False))
    except ValueError:
        return False


def split_experiments(cells: list[Cell]) -> tuple[list[Cell], list[Cell]]:
    """(the paper's methods' cells, the experiment cells), each method's config read once."""
    flags = {m: is_experiment(m) for m in {c.method for c in cells}}
    return [c for c in cells if not flags[c.method]], [c for c in cells if flags[c.method]]


def table_one_cells(cells: list[Cell]) -> list[Cell]:
    """Table I's cells: the paper's methods and, beside them, this package's pixel recipes (trials by name)."""
    paper_cells, _ = split_experiments(cells)
    recipes = (PIXEL_RECIPE, GOAL_COMMAND_RECIPE)
    return paper_cells + [c for c in cells if c.obs == "pixels" and c.method in recipes]


def sort_key(cell: Cell) -> tuple[int, int, str]:
    order = METHOD_ORDER.index(cell.method) if cell.method in METHOD_ORDER else -1
    return (cell.obs == "state", order, cell.cell)


def _paper_steps(steps: float | None) -> str:
    return "never" if steps is None else f"{steps / 1000:.0f}k"


def _paper_cell(values: tuple[float | None, float, float]) -> str:
    to_90, conv, final = values
    return f"{_paper_steps(to_90)} / {_paper_steps(conv)} / {final:.0f}"


def table_markdown(cells: list[Cell]) -> str:
    by_row: dict[str, dict[str, Cell]] = defaultdict(dict)
    for cell in sorted(cells, key=sort_key):
        by_row[cell.cell][cell.task] = cell
    tasks = [t for t in TASKS if any(c.task == t for c in cells)] or list(TASKS)
    head = "| method | obs | " + " | ".join(TASK_TITLES[t] for t in tasks) + " |"
    lines = [
        "Steps to 90% success / steps to convergence / final success % — online env steps, median "
        '[min–max] over seeds; (n seeds, budget reached). Metrics: "Metrics" above.',
        "",
        head,
        "|" + "---|" * (len(tasks) + 2),
    ]
    for row in by_row.values():
        any_cell = next(iter(row.values()))
        entries = []
        for task in tasks:
            cell = row.get(task)
            if cell is None:
                entries.append("–")
                continue
            m = list(cell.metrics().values())
            text = (
                f"{summarize([x.steps_to_90 for x in m]).steps()} / "
                f"{summarize([x.steps_to_convergence for x in m]).steps()} / "
                f"{summarize([x.final_success for x in m]).percent()}"
            )
            budget = cell.budget
            cut = "" if budget >= PAPER_BUDGET[task] else f", cut at {budget / 1000:g}k"
            entries.append(f"{text} ({len(m)} seed{'s' * (len(m) > 1)}{cut})")
        lines.append(
            f"| {method_label(any_cell.method, any_cell.obs)} | {any_cell.obs} | "
            + " | ".join(entries)
            + " |"
        )
    for label, row in PAPER_TABLE.items():
        lines.append(f"| {label} (paper) | pixels | " + " | ".join(_paper_cell(row[t]) for t in tasks) + " |")
    lines += [
        "",
        'Paper budgets used for "cut at": the largest step count the paper\'s table reports per task: '
        + ", ".join(f"{TASK_TITLES[t]} {PAPER_BUDGET[t] / 1000:g}k" for t in tasks)
        + ". A cut cell's numbers are what it reached by then, never extrapolated.",
    ]
    lines += handover_lines(cells)
    return "\n".join(lines) + "\n"


def handover_lines(cells: list[Cell]) -> list[str]:
    """The offline -> online hand-over per cell: end-of-offline success, the lowest after it, final."""
    rows = []
    for cell in sorted(cells, key=sort_key):
        m = [x for x in cell.metrics().values() if x.offline_end_success is not None]
        if not m or all(x.lowest_after_offline is None for x in m):
            continue
        start = summarize([x.offline_end_success for x in m]).percent()
        low = summarize([x.lowest_after_offline for x in m if x.lowest_after_offline is not None]).percent()
        during = [x.lowest_in_transition for x in m if x.lowest_in_transition is not None]
        trans = summarize(during).percent() if during else "–"
        final = summarize([x.final_success for x in m]).percent()
        rows.append(
            f"| {TASK_TITLES[cell.task]} | {method_label(cell.method, cell.obs)} | {cell.obs} | {start} | {trans} "
            f"| {low} | {final} |"
        )
    if not rows:
        return []
    return [
        "",
        "The offline → online hand-over (success %, median [min–max] over seeds): at the end of the offline "
        "phase (online step 0), the lowest evaluation during the transition (0 < f(t) < 1; – when the method "
        "has none), the lowest after step 0 overall, and final.",
        "",
        "| task | method | obs | end of offline | lowest in transition | lowest after | final |",
        "|---|---|---|---|---|---|---|",
        *rows,
    ]


# The shipped recipe (configs/recipes/<task>_state.json), the label-free pixel recipe
# (configs/recipes/reach_pixels.json), the goal-as-command pixel recipe (configs/recipes/pick_and_place_pixels.json)
# and the paper's method, for the README's headline.
RECIPE = "o2o_demo_rl"
PIXEL_RECIPE = "o2o_demo_rl_frozen_64px_hindsight_utd2"
PIXEL_RECIPE_FIRST = (
    "o2o_demo_rl_frozen_64px_hindsight"  # (1 update per env step; on PickAndPlace only it ran)
)
GOAL_COMMAND_RECIPE = "o2o_demo_rl_goal_vector_64px_utd2"
GOAL_COMMAND_RECIPE_FIRST = "o2o_demo_rl_goal_vector_64px"  # (1 update per env step)
# each entry: the methods to show, the first one that has a cell on the task
HEADLINE = (
    ((RECIPE,), "state"),
    ((PIXEL_RECIPE, PIXEL_RECIPE_FIRST), "pixels"),
    ((GOAL_COMMAND_RECIPE, GOAL_COMMAND_RECIPE_FIRST), "pixels"),
    (("o2o",), "state"),
    (("o2o",), "pixels"),
)


def headline_markdown(cells: list[Cell]) -> str:
    """The README's table: per task, the shipped recipes (state; pixels: the goal seen by the cameras, and the
    goal as a command) and the paper's method (state and pixels) beside the paper's own numbers: seeds, end of
    offline, steps to 90%, final success."""
    lines = [
        "| task | method | obs | seeds | end of offline | steps to 90% | final success | budget |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for task in TASKS:
        by_name = {c.cell: c for c in cells if c.task == task}
        for methods, obs in HEADLINE:
            cell = next((by_name[n] for n in (cell_name(m, obs) for m in methods) if n in by_name), None)
            if cell is None:
                continue
            method = cell.method
            m = list(cell.metrics().values())
            start = [x.offline_end_success for x in m if x.offline_end_success is not None]
            lines.append(
                f"| {TASK_TITLES[task]} | {method_label(method, obs)} | {obs} | {len(m)} | "
                f"{summarize(start).percent() if start else '–'} | {summarize([x.steps_to_90 for x in m]).steps()} | "
                f"{summarize([x.final_success for x in m]).percent()} | {cell.budget / 1000:g}k |"
            )
        to_90, _, final = PAPER_TABLE["O2O with GSI"][task]
        lines.append(
            f"| {TASK_TITLES[task]} | the paper's O2O (reported) | pixels | – | – | {_paper_steps(to_90)} | "
            f"{final:.0f} | {PAPER_BUDGET[task] / 1000:g}k |"
        )
    return "\n".join(lines) + "\n"


def stage_lines(cells: list[Cell]) -> list[str]:
    """Where the multi-stage tasks fail: per cell, the share of evaluation episodes that reached each stage,
    at the end of the offline phase and at the final evaluation (median over seeds)."""
    rows = []
    for cell in sorted(cells, key=sort_key):
        seeds = cell.seed_rows()
        last = [rows_[-1] for rows_ in seeds.values()]
        names = [k for k in last[0] if k.startswith("stage_") and k != "stage_at_goal"] if last else []
        if not names or cell.task == "reach":
            continue
        first = [next((r for r in rows_ if r["env_step"] == 0), None) for rows_ in seeds.values()]

        rows.append(
            f"| {TASK_TITLES[cell.task]} | {method_label(cell.method, cell.obs)} (`{cell.method}`) | {cell.obs} | "
            f"{len(seeds)} | {_stages(first, names)} | {_stages(last, names)} |"
        )
    if not rows:
        return []
    return [
        "",
        "Stages (envs/stages.py): the share of evaluation episodes that reached each stage at some step, % "
        "(median [min–max] over seeds), at the end of the offline phase and at the last evaluation.",
        "",
        "| task | method | obs | seeds | end of offline | last evaluation |",
        "|---|---|---|---|---|---|",
        *rows,
    ]


def _stages(evals: list[dict[str, Any] | None], names: list[str]) -> str:
    evals = [e for e in evals if e is not None]
    if not evals:
        return "–"
    return ", ".join(
        f"{k.removeprefix('stage_')} {summarize([e.get(k, 0.0) for e in evals]).percent()}" for k in names
    )


def camera_rig(cell: Cell) -> str:
    """The camera rig a pixel cell's encoder saw (read from its seeds' resolved configs)."""
    # an encoder from before camera rigs were named saw the first rig ("paper", envs/cameras.py)
    return (cell.policy.get("encoder_config") or {}).get("camera_rig") or "paper"


def goal_input(cell: Cell) -> str:
    """How the goal (and any simulator label) reaches a cell's policy: through the cameras only, also as the
    xyz a user commands (goal_vector), or as the true xyz a simulator gives (read from its seeds' resolved
    configs)."""
    if cell.obs == "state":
        return "xyz (state)"
    policy = cell.policy
    notes = [f"cameras ({camera_rig(cell)} rig)"]
    if policy.get("goal_vector"):
        notes.append("goal xyz as a command")
    if policy.get("privileged_environment_state"):
        notes.append("actor reads true xyz (sim)")
    if policy.get("privileged_critic"):
        notes.append("critic reads true xyz (sim)")
    if (policy.get("encoder_config") or {}).get("environment_state_weight", 0) > 0:
        notes.append("encoder trained on sim xyz")
    return "; ".join(notes)


def experiment_lines(cells: list[Cell]) -> list[str]:
    """The experiment cells, each task and observation mode beside its default O2O cell (the reference)."""
    _, experiments = split_experiments(cells)
    if not experiments:
        return []
    groups = sorted({(c.task, c.obs) for c in experiments}, key=lambda g: (TASKS.index(g[0]), g[1]))
    rows = []
    for task, obs in groups:
        references = {cell_name("o2o", obs), cell_name("o2o_demo_rl", obs)}  # the paper's method, the recipe
        reference = [c for c in cells if c.task == task and c.obs == obs and c.cell in references]
        group = reference + sorted(
            (c for c in experiments if c.task == task and c.obs == obs), key=lambda c: c.cell
        )
        for cell in group:
            m = list(cell.metrics().values())
            start = [x.offline_end_success for x in m if x.offline_end_success is not None]
            about = "reference" if cell in reference else load_method(cell.method)["about"]
            rows.append(
                f"| {TASK_TITLES[task]} | `{cell.method}` | {obs} | {goal_input(cell)} | {len(m)} | "
                f"{summarize(start).percent() if start else '–'} | "
                f"{summarize([x.steps_to_90 for x in m]).steps()} | "
                f"{summarize([x.final_success for x in m]).percent()} | "
                f"{cell.budget / 1000:g}k | {about} |"
            )
    return [
        "",
        "Experiments of this project (not the paper's methods; `configs/trials/`), beside the paper's O2O "
        "and the shipped recipe (`o2o_demo_rl`) as references: success % at the end of the offline phase, steps to "
        '90% and final success %, median [min–max] over seeds (metrics as in the table above). "goal input": how '
        "the goal reaches the policy, through the cameras only or also as the simulator's xyz (and where).",
        "",
        "| task | method | obs | goal input | seeds | end of offline | steps to 90% | final | budget | what changes |",
        "|---|---|---|---|---|---|---|---|---|---|",
        *rows,
    ]


def aggregate(results: Path) -> dict[str, Any]:
    """Write table.md, the figures and cells.json into ``results``; returns what was written."""
    results = Path(results)
    cells = load_cells(results)
    if not cells:
        raise FileNotFoundError(
            f"no benchmark cells under {results} (expected <task>/<cell>/seed<k>/eval.jsonl)"
        )
    table = table_markdown(table_one_cells(cells))
    lines = experiment_lines(cells) + stage_lines(cells) + actor_learner_lines(results, TASK_TITLES)
    table += "\n".join(lines) + "\n"
    (results / "table.md").write_text(table)
    (results / "headline.md").write_text(headline_markdown(cells))
    from lerobot_o2o.bench.figures import write_figures  # (the figures read this module's cells)

    figures = write_figures(cells, results)
    # per seed over its whole log (the tables cut a cell's seeds at their common budget)
    summary = {
        f"{c.task}/{c.cell}": {f"seed{s}": asdict(m) for s, m in c.metrics(common_budget=False).items()}
        for c in cells
    }
    write_json(results / "cells.json", summary)
    return {
        "table": results / "table.md",
        "headline": results / "headline.md",
        "figures": figures,
        "cells": len(cells),
    }
