"""What a pixel cell's offline phase alone learns on another encoder: the block touched and the success at
its end, in docs/experiments/push-scene-block.md.

A method's config (benchmarks/run_cell.py's composition) with ``online_steps`` 0 and ``--encoder_path``
in place of its encoder: the offline TD3+BC phase on the demos, then its 20 evaluation episodes; the
end-of-offline evaluation is printed and added to ``--out`` under ``<task>/<method>/<name>/seed<N>``.

    python experiments/offline_phase.py --task push --method o2o_demo_rl_goal_vector_64px_utd2 \
      --encoder_path outputs/encoders/push_expert_64_unmarked_scene --name scene --seed 0
"""

import argparse
import json
import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KEPT = ("success", "stage_touched", "stage_moved_to_goal", "episodes")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", required=True)
    parser.add_argument("--method", required=True)
    parser.add_argument("--encoder_path", required=True)
    parser.add_argument("--name", required=True, help="the encoder's row name")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--work_dir", default="outputs/offline_phase")
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "offline_phase.json"))
    args = parser.parse_args()

    from lerobot_o2o.bench.cells import cell_name, run_cell
    from lerobot_o2o.bench.metrics import read_eval_log
    from lerobot_o2o.utils.io import write_json

    key = f"{args.task}/{args.method}/{args.name}/seed{args.seed}"
    runs = Path(args.work_dir) / args.name  # one folder per encoder: the cell's own layout inside it
    run_dir = runs / args.task / cell_name(args.method, "pixels") / f"seed{args.seed}"
    shutil.rmtree(run_dir, ignore_errors=True)  # a fresh offline phase each time: nothing to resume
    run_cell(
        args.task,
        args.method,
        args.seed,
        obs="pixels",
        online_steps=0,
        runs_root=runs,
        results_root=runs / "results",
        extra_args=[f"--policy.encoder_path={args.encoder_path}"],
    )
    row = read_eval_log(run_dir / "eval.jsonl")[-1]
    result = {k: float(row[k]) for k in KEPT} | {"encoder_path": args.encoder_path}
    out = Path(args.out)
    results = json.loads(out.read_text()) if out.exists() else {}
    results[key] = result
    write_json(out, dict(sorted(results.items())))
    print(key, result)


if __name__ == "__main__":
    main()
