"""The numbers behind resets to demo states (``demo_reset_ratio``), in docs/method.md and docs/experiments.md.

1. How far the shipped expert demos, replayed from their recorded reset seeds, stray from their recording
   with and without refreshing the kinematics after each step (what the recording's rendering did): the
   largest block and gripper distance over each task's 10 demos, in cm.
2. How often the training episodes of the ``o2o_demo_rl_demo_resets`` cells succeeded, those started from a
   demo state against those from the env's own resets (the eval rows' ``explore_*`` columns, summed over
   each run).

``python experiments/demo_resets.py`` prints both and writes ``benchmarks/results/demo_resets.json``.
"""

import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
TASKS = ("reach", "push", "pick_and_place")


def replay_drift(task: str, refresh: bool) -> dict[str, float]:
    """The largest block and gripper distance (cm) from the recording over the task's expert demos."""
    import pyarrow.parquet as pq

    from lerobot_o2o.envs import O2OFetchEnv

    root = ROOT / "datasets" / f"{task}_expert"
    frames = pq.read_table(root / "data" / "chunk-000" / "file-000.parquet").to_pandas()
    episodes = pq.read_table(root / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pandas()
    env = O2OFetchEnv(task, obs_type="state", render_mode=None)
    block, gripper = 0.0, 0.0
    for episode, seed in zip(episodes["episode_index"], episodes["seed"], strict=True):
        rows = frames[frames["episode_index"] == episode]
        env.reset(seed=int(seed))
        for state, env_state, action in zip(
            rows["observation.state"], rows["observation.environment_state"], rows["action"], strict=True
        ):
            block = max(block, float(np.linalg.norm(env.state.environment_state[:3] - env_state[:3])))
            gripper = max(gripper, float(np.linalg.norm(env.state.agent_pos[:3] - state[:3])))
            env.step(np.asarray(action, dtype=np.float32))
            if refresh:
                env.refresh_kinematics()
    env.close()
    return {"block_cm": round(100 * block, 2), "gripper_cm": round(100 * gripper, 2)}


def episode_success(run: Path) -> dict[str, float]:
    """Success of a run's training episodes, from demo states and from the env's resets."""
    rows = [json.loads(line) for line in (run / "eval.jsonl").read_text().splitlines()]

    def share(count: str, success: str) -> tuple[int, float]:
        n = sum(r.get(count, 0) for r in rows)
        won = sum(r.get(count, 0) * r.get(success, 0.0) for r in rows)
        return n, round(won / max(n, 1), 3)

    n_demo, demo = share("explore_demo_start_episodes", "explore_demo_start_success")
    n_own, own = share("explore_episodes", "explore_success")
    return {"demo_start_episodes": n_demo, "demo_start_success": demo, "episodes": n_own, "success": own}


def main() -> None:
    out: dict[str, dict] = {"replay_drift": {}, "episode_success": {}}
    for task in TASKS:
        out["replay_drift"][task] = {
            "without_refresh": replay_drift(task, refresh=False),
            "with_refresh": replay_drift(task, refresh=True),
        }
        print(task, "replay drift", out["replay_drift"][task])
    for cell in sorted(RESULTS.glob("*/o2o_demo_rl_demo_resets_state")):
        for run in sorted(cell.glob("seed*")):
            out["episode_success"][f"{cell.parent.name}/{run.name}"] = stats = episode_success(run)
            print(cell.parent.name, run.name, stats)
    (RESULTS / "demo_resets.json").write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
