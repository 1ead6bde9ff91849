"""How the shipped non-expert datasets' seeds were chosen.

    python experiments/non_expert_seeds.py [--target 2] [--episodes 10]

The non-expert's success rate is ~20% (benchmarks/expert_success.py, 100 episodes), but 10 episodes drawn
at one seed can land anywhere from 0/10 to 5/10. So that the 10-episode non-expert dataset of each task
matches the rate the ablation is about, we take the first base seed (1000, 1010, ...) whose 10 episodes —
rolled out exactly as `lerobot-o2o-record --mode=non_expert --seed=<base>` would (same env, expert seed
and episode seeds; state only, so it takes seconds) — have `--target` successes at the final step.
"""

from __future__ import annotations

import argparse

from lerobot_o2o.envs import TASKS, O2OFetchEnv
from lerobot_o2o.experts import make_expert


def successes(env: O2OFetchEnv, task: str, base_seed: int, episodes: int) -> int:
    expert = make_expert(task, "non_expert", seed=base_seed)
    total = 0
    for k in range(episodes):
        env.reset(seed=base_seed + k)
        expert.reset()
        for _ in range(50):
            *_, info = env.step(expert.act(env.state))
        total += bool(info["is_success"])
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--target", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args()
    for task in TASKS:
        env = O2OFetchEnv(task, obs_type="state")
        tried = {}
        for base in range(1000, 2000, 10):
            tried[base] = successes(env, task, base, args.episodes)
            if tried[base] == args.target:
                break
        print(f"{task}: seed {base} ({args.target}/{args.episodes}); tried {tried}")


if __name__ == "__main__":
    main()
