"""Does a code change change any number? Pinned short runs of every shipped state recipe at two commits.

    python benchmarks/pinned_runs.py --base <commit> [--head HEAD] [--tasks reach push pick_and_place]
        [--out benchmarks/results/pinned_runs.json] [--work_dir outputs/pinned_runs]

Each commit is checked out in a worktree of its own (``git worktree``; nothing in this checkout changes),
and each task's shipped recipe (``configs/recipes/<task>_state.json``, or ``--config`` for a layout that moved
it) runs there with the package of that commit (``PYTHONPATH``), on one torch thread, with a budget cut
to a few minutes: ``--offline_steps`` updates, ``--online_steps`` env steps, an evaluation every
``--eval_every`` of ``--eval_episodes`` episodes. Both commits run on this machine one after the other, so
the same code gives the same bits: floats differ across CPU models, so the comparison is between two
runs here, never against a stored file. Every eval row (success, returns, the training metrics, per
episode) and every tensor of the final policy are compared exactly; the report lists what differs.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ("configs/o2o/{task}_state.json", "configs/recipes/{task}_state.json")  # where a layout keeps them


def git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, check=True, capture_output=True, text=True).stdout.strip()


def checkout(commit: str, work_dir: Path) -> Path:
    """A worktree of ``commit`` under ``work_dir`` (made once, reused)."""
    sha = git("rev-parse", commit)
    tree = work_dir / "trees" / sha[:12]
    if not (tree / ".git").exists():
        shutil.rmtree(tree, ignore_errors=True)
        tree.parent.mkdir(parents=True, exist_ok=True)
        git("worktree", "add", "--detach", str(tree), sha)
    return tree


def run(tree: Path, task: str, out: Path, args: argparse.Namespace) -> float:
    """One pinned run of ``task``'s recipe with ``tree``'s code; returns its wall time."""
    config = args.config or next((c for c in CONFIGS if (tree / c.format(task=task)).is_file()), CONFIGS[0])
    shutil.rmtree(out, ignore_errors=True)
    command = [
        sys.executable,
        "-m",
        "lerobot_o2o.scripts.train",
        f"--config_path={config.format(task=task)}",
        f"--policy.offline_steps={args.offline_steps}",
        f"--online_steps={args.online_steps}",
        f"--eval.every={args.eval_every}",
        f"--eval.episodes={args.eval_episodes}",
        f"--checkpoint_every={args.online_steps}",
        "--torch_threads=1",
        "--seed=0",
        f"--output_dir={out}",
    ]
    env = {**os.environ, "PYTHONPATH": str(tree), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    tic = time.perf_counter()
    result = subprocess.run(command, cwd=tree, env=env, capture_output=True, text=True)
    if result.returncode:
        sys.exit(f"pinned_runs.py: {task} at {tree.name} failed:\n{result.stderr[-3000:]}")
    return time.perf_counter() - tic


def compare(base: Path, head: Path) -> dict:
    """What differs between two runs: eval rows key by key, final policy tensors by name."""
    from safetensors.torch import load_file

    rows = [[json.loads(line) for line in (d / "eval.jsonl").read_text().splitlines()] for d in (base, head)]
    differences = []
    if len(rows[0]) != len(rows[1]):
        differences.append(f"{len(rows[0])} eval rows against {len(rows[1])}")
    for a, b in zip(*rows, strict=False):
        for key in sorted(a.keys() | b.keys()):
            if a.get(key) != b.get(key):
                differences.append(f"env step {a.get('env_step')}: {key} {a.get(key)!r} -> {b.get(key)!r}")
    weights = [load_file(d / "policy" / "model.safetensors") for d in (base, head)]
    for name in sorted(weights[0].keys() | weights[1].keys()):
        if name not in weights[0] or name not in weights[1]:
            differences.append(f"tensor {name} only in the {'head' if name in weights[1] else 'base'} policy")
        elif not weights[0][name].equal(weights[1][name]):
            gap = (weights[0][name].float() - weights[1][name].float()).abs().max().item()
            differences.append(f"tensor {name} differs (max {gap:.3g})")
    return {
        "rows": len(rows[1]),
        "tensors": len(weights[1]),
        "identical": not differences,
        "differences": differences,
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--base", required=True, help="the commit before the change")
    parser.add_argument("--head", default="HEAD", help="the commit after it (default: HEAD)")
    parser.add_argument("--tasks", nargs="*", default=["reach", "push", "pick_and_place"])
    parser.add_argument(
        "--config", default=None, help="config path template with {task} (default: the recipe)"
    )
    parser.add_argument("--offline_steps", type=int, default=300)
    parser.add_argument("--online_steps", type=int, default=1000)
    parser.add_argument("--eval_every", type=int, default=500)
    parser.add_argument("--eval_episodes", type=int, default=5)
    parser.add_argument("--work_dir", default="outputs/pinned_runs")
    parser.add_argument("--out", default="benchmarks/results/pinned_runs.json")
    args = parser.parse_args()
    if git("status", "--porcelain", "--untracked-files=no") and args.head == "HEAD":
        print("note: this checkout has uncommitted changes; --head=HEAD runs the last commit without them")
    work_dir = (ROOT / args.work_dir).resolve()
    commits = {name: git("rev-parse", getattr(args, name)) for name in ("base", "head")}
    trees = {name: checkout(sha, work_dir) for name, sha in commits.items()}
    report = {"base": commits["base"], "head": commits["head"], "machine": os.uname().machine, "tasks": {}}
    settings = "_".join(
        str(getattr(args, k)) for k in ("offline_steps", "online_steps", "eval_every", "eval_episodes")
    )
    for task in args.tasks:
        runs = {name: work_dir / "runs" / f"{sha[:12]}_{settings}" / task for name, sha in commits.items()}
        seconds = {  # (a commit's run gives the same bits every time here: made once, then reused)
            name: "cached" if (out / "policy").is_dir() else run(trees[name], task, out, args)
            for name, out in runs.items()
        }
        result = compare(runs["base"], runs["head"])
        report["tasks"][task] = {**result, "seconds": seconds}
        verdict = "identical" if result["identical"] else f"{len(result['differences'])} differences"
        print(f"{task}: {verdict} ({result['rows']} eval rows, {result['tensors']} tensors)")
        for line in result["differences"][:10]:
            print(f"  {line}")
    report["settings"] = {
        k: getattr(args, k) for k in ("offline_steps", "online_steps", "eval_every", "eval_episodes")
    }
    out = ROOT / args.out
    out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"report: {out}")
    sys.exit(0 if all(t["identical"] for t in report["tasks"].values()) else 1)


if __name__ == "__main__":
    main()
