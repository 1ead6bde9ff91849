"""Success rate of the scripted experts and non-experts on held-out seeds (state only, no rendering).

    MUJOCO_GL=egl python benchmarks/expert_success.py --episodes 100

An episode is labelled by ``info["is_success"]`` at its FINAL (50th) step; success at ANY step is reported
too. The experts were tuned on seeds 0..199, so the benchmark starts at ``--seed-offset`` 10000.
Writes a JSON file and prints a Markdown table.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import gymnasium as gym
import gymnasium_robotics
import mujoco
import numpy as np

from lerobot_o2o.envs.state import FetchState
from lerobot_o2o.experts import MODES, NON_EXPERT_RANDOM_ACTION_PROB, TASKS, make_expert

STOCK_GYM_IDS = {"reach": "FetchReach-v4", "push": "FetchPush-v4", "pick_and_place": "FetchPickAndPlace-v4"}


def evaluate(task: str, mode: str, episodes: int, seed_offset: int) -> dict:
    env = gym.make(STOCK_GYM_IDS[task])
    # The non-expert's noise is seeded from the first env seed, so a run is reproducible end to end.
    expert = make_expert(task, mode, seed=seed_offset)
    final, anytime, steps = [], [], 0
    start = time.perf_counter()
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed_offset + episode)
        expert.reset()
        successes = []
        terminated = truncated = False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(expert.act(FetchState.from_goal_obs(obs)))
            successes.append(bool(info["is_success"]))
            steps += 1
        final.append(successes[-1])
        anytime.append(any(successes))
    wall = time.perf_counter() - start
    env.close()
    return {
        "task": task,
        "mode": mode,
        "gym_id": STOCK_GYM_IDS[task],
        "random_action_prob": NON_EXPERT_RANDOM_ACTION_PROB[task] if mode == "non_expert" else 0.0,
        "episodes": episodes,
        "seeds": [seed_offset, seed_offset + episodes - 1],
        "success_final": float(np.mean(final)),
        "success_any": float(np.mean(anytime)),
        "steps": steps,
        "wall_s": round(wall, 2),
    }


def markdown_table(results: list[dict]) -> str:
    lines = [
        "| task | mode | p(random) | success (final step) | success (any step) | episodes | wall (s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in results:
        lines.append(
            f"| {r['task']} | {r['mode']} | {r['random_action_prob']:.2f} | {r['success_final']:.0%} "
            f"| {r['success_any']:.0%} | {r['episodes']} | {r['wall_s']:.1f} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed-offset", type=int, default=10000, help="first env seed (tuning used 0..199)")
    parser.add_argument("--tasks", nargs="+", choices=TASKS, default=list(TASKS))
    parser.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES))
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/expert_success.json"))
    args = parser.parse_args()

    gym.register_envs(gymnasium_robotics)
    results = [evaluate(t, m, args.episodes, args.seed_offset) for t in args.tasks for m in args.modes]
    report = {
        "definition": "success_final = info['is_success'] at the last of the 50 steps (labels an episode); "
        "success_any = at any step",
        "versions": {
            "python": platform.python_version(),
            "gymnasium": gym.__version__,
            "gymnasium_robotics": getattr(gymnasium_robotics, "__version__", "unknown"),
            "mujoco": mujoco.__version__,
        },
        "machine": f"{platform.machine()}, {platform.processor() or 'cpu'}",
        "results": results,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    from lerobot_o2o.utils.io import write_json

    write_json(args.out, report)
    print(markdown_table(results))
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
