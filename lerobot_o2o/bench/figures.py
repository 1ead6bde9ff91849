"""The benchmark's figures (``curves_<task>.png``, ``ablation_reach.png``, ``gsi_pick_and_place.png``,
``experiments_<task>.png``) from the cells ``report.py`` loads; ``report.aggregate`` writes them."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from lerobot_o2o.bench.cells import cell_name
from lerobot_o2o.bench.report import (
    ABLATION,
    GSI_FIGURE,
    GSI_RECIPE_FIGURE,
    TASK_TITLES,
    TASKS,
    Cell,
    camera_rig,
    method_label,
    sort_key,
    split_experiments,
)


def success_curve(
    cell: Cell, key: str = "success"
) -> tuple[list[int], list[float], list[float], list[float]]:
    """Mean, min and max over seeds per evaluated step of ``key`` (success, or a ``stage_*`` column), up to
    the cell's common budget (past it the mean would switch to the seeds that were continued)."""
    by_step: dict[int, list[float]] = defaultdict(list)
    for rows in cell.seed_rows().values():
        for r in rows:
            by_step[int(r["env_step"])].append(100 * float(r.get(key, 0.0)))
    steps = sorted(by_step)
    mean = [sum(by_step[s]) / len(by_step[s]) for s in steps]
    return steps, mean, [min(by_step[s]) for s in steps], [max(by_step[s]) for s in steps]


# Identical curves (e.g. flat ones) would hide each other: each cell also gets its own dash and marker.
_STYLES = [("-", "o"), ("--", "s"), ("-.", "^"), (":", "D"), ((0, (5, 1, 1, 1)), "v"), ((0, (1, 2)), "P")]


def _plot_cells(ax, cells: list[Cell], key: str = "success", labels: dict[str, str] | None = None) -> None:
    for i, cell in enumerate(cells):
        steps, mean, low, high = success_curve(cell, key)
        name = (labels or {}).get(cell.cell) or method_label(cell.method, cell.obs)
        view = cell.obs if cell.obs == "state" else f"pixels, {camera_rig(cell)} rig"  # (rigs can differ)
        label = f"{name} ({view}, {len(cell.seeds)} seed{'s' * (len(cell.seeds) > 1)})"
        dash, marker = _STYLES[i % len(_STYLES)]
        (line,) = ax.plot(steps, mean, ls=dash, marker=marker, ms=3.5, mfc="none", lw=1.2, label=label)
        if len(cell.seeds) > 1:
            ax.fill_between(steps, low, high, color=line.get_color(), alpha=0.15)
    ylabel = "success % (final step)" if key == "success" else f"episodes: {key.removeprefix('stage_')} (%)"
    ax.set(xlabel="online env steps", ylabel=ylabel, ylim=(-5, 105))
    ax.grid(alpha=0.3)
    _legend(ax, len(cells))


def _legend(ax, entries: int) -> None:
    """Inside the axes for a few curves; beside them for many (inside, it covered curves)."""
    if entries > 5:
        legend = ax.legend(fontsize=6.5, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
        legend.set_in_layout(False)  # tight_layout would shrink the axes for it; _save widens the canvas
    else:
        ax.legend(fontsize=6.5, loc="best")


def _panels(plt, count: int):
    """One panel per observation mode, stacked: a legend beside one panel then never covers the next."""
    fig, axes = plt.subplots(count, 1, figsize=(6.5, 4 * count), squeeze=False)
    return fig, list(axes[:, 0])


def _transition_steps(cell: Cell) -> int:
    return int(cell.policy.get("transition_steps", 0) or 0)


def write_figures(cells: list[Cell], out: Path) -> list[Path]:
    all_cells = cells
    cells, experiment_cells = split_experiments(all_cells)  # the paper's figures show the paper's methods
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for task in TASKS:
        group = sorted((c for c in cells if c.task == task), key=sort_key)
        if not group:
            continue
        modes = sorted({c.obs for c in group}, reverse=True)  # pixels first
        fig, axes = _panels(plt, len(modes))
        for ax, mode in zip(axes, modes, strict=True):
            _plot_cells(ax, [c for c in group if c.obs == mode])
            ax.set_title(f"{TASK_TITLES[task]} ({mode}): mean, band = min–max over seeds", fontsize=9)
        fig.tight_layout()
        written.append(_save(fig, out / f"curves_{task}.png"))

    ablation = [c for c in cells if c.task == "reach" and c.method in ABLATION]
    if ablation:
        modes = sorted({c.obs for c in ablation}, reverse=True)
        fig, axes = _panels(plt, len(modes))
        for ax, mode in zip(axes, modes, strict=True):
            group = sorted((c for c in ablation if c.obs == mode), key=lambda c: ABLATION.index(c.method))
            _plot_cells(ax, group)
            o2o = next((c for c in group if c.method == "o2o"), None)
            if o2o is not None and _transition_steps(o2o):
                ax.axvspan(0, _transition_steps(o2o), color="grey", alpha=0.12, label="O2O transition")
                _legend(ax, len(group) + 1)
            ax.set_title(f"Reach ({mode}): offline-to-online ablation", fontsize=9)
        fig.tight_layout()
        written.append(_save(fig, out / "ablation_reach.png"))

    for task in TASKS:
        group = [c for c in experiment_cells if c.task == task]
        if not group:
            continue
        modes = sorted({c.obs for c in group}, reverse=True)
        fig, axes = _panels(plt, len(modes))
        for ax, mode in zip(axes, modes, strict=True):
            ref = [c for c in all_cells if c.task == task and c.cell == cell_name("o2o", mode)]
            _plot_cells(ax, ref + sorted((c for c in group if c.obs == mode), key=lambda c: c.cell))
            ax.set_title(f"{TASK_TITLES[task]} ({mode}): experiments vs the default O2O", fontsize=9)
        fig.tight_layout()
        written.append(_save(fig, out / f"experiments_{task}.png"))

    gsi = [c for c in cells if c.task == "pick_and_place" and c.obs == "pixels" and c.method in GSI_FIGURE]
    if gsi:
        fig, ax = plt.subplots(figsize=(6.5, 4))
        _plot_cells(ax, sorted(gsi, key=lambda c: GSI_FIGURE.index(c.method)))
        ax.set_title("PickAndPlace (pixels): GSI x expert / non-expert encoder", fontsize=9)
        fig.tight_layout()
        written.append(_save(fig, out / "gsi_pick_and_place.png"))

    recipe = [c for c in all_cells if c.task == "pick_and_place" and c.cell in GSI_RECIPE_FIGURE]
    if recipe:
        recipe.sort(key=lambda c: list(GSI_RECIPE_FIGURE).index(c.cell))
        fig, axes = _panels(plt, 2)  # success, and the stage the runs were still climbing: the grasp
        for ax, key in zip(axes, ("success", "stage_grasped"), strict=True):
            _plot_cells(ax, recipe, key, GSI_RECIPE_FIGURE)
        axes[0].set_title(
            "PickAndPlace (pixels, the goal through the cameras), label-free recipe: GSI x encoder data",
            fontsize=9,
        )
        axes[1].set_title("the same runs: episodes in which the block was grasped", fontsize=9)
        fig.tight_layout()
        written.append(_save(fig, out / "gsi_pick_and_place_recipe.png"))
    return written


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    tmp = path.with_name(f".{path.name}.partial.png")
    legends = [legend for ax in fig.axes if (legend := ax.get_legend()) is not None]
    # bbox_inches="tight" widens the canvas to a legend placed beside the axes (see _legend)
    fig.savefig(tmp, dpi=120, bbox_inches="tight", bbox_extra_artists=legends)
    plt.close(fig)
    tmp.replace(path)
    return path
