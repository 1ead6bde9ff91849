"""Evaluate saved policies on more episodes than the training run's evaluations (a few minutes per policy).

A benchmark cell evaluates on 20 episodes every 1000 env steps: one standard error is ~11 points near 50%
success. This re-evaluates saved policies (a run's ``policy/``, ``offline_checkpoint/policy`` or
``checkpoint/policy``) with the trainer's own routine (``lerobot_o2o.rl.evaluate``: deterministic actions,
reset seeds ``eval_seed, eval_seed + 1, ...``, success at the final step and at any step), so the first 20
episodes are the ones the run evaluated on. A pixel policy's env gives only pixels and robot state, as at deployment.

    python benchmarks/policy_eval.py --episodes 100 --out benchmarks/results/reach/policy_eval/NAME.json \
        --policies RUN/offline_checkpoint/policy RUN/policy

A folder without saved processors (checkpoints written before the trainer saved them there hold weights and
config only) is normalised with the dataset's statistics, as the trainer does. A rerun skips the policies already evaluated
with the same task, episodes and eval seed.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> None:
    sys.path.insert(0, str(ROOT))
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--policies", type=Path, nargs="+", required=True, help="saved policy folders")
    parser.add_argument("--task", default="reach")
    parser.add_argument("--dataset_root", type=Path, default=None, help="default: datasets/<task>_expert")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--eval_seed", type=int, default=100_000, help="the trainer's default eval seed")
    parser.add_argument("--out", type=Path, required=True, help="results JSON (rows keyed by folder)")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)

    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies import make_pre_post_processors as load_processors

    import lerobot_policy_o2o  # noqa: F401  (registers the policy types)
    from lerobot_o2o.policies import make_pre_post_processors, policy_class
    from lerobot_o2o.rl.evaluate import evaluate, make_policy_env
    from lerobot_o2o.rl.observations import Featurizer
    from lerobot_o2o.utils.io import write_json

    out = args.out
    results = json.loads(out.read_text()) if out.exists() else {"rows": {}}
    root = args.dataset_root or ROOT / "datasets" / f"{args.task}_expert"
    stats = None
    for path in args.policies:
        key, wanted = str(path), {"task": args.task, "episodes": args.episodes, "eval_seed": args.eval_seed}
        done = results["rows"].get(key)
        if done is not None and all(done.get(k) == v for k, v in wanted.items()):
            print(key, done, "(done before)")
            continue  # a row of other episodes or seeds is redone, never relabelled
        config = PreTrainedConfig.from_pretrained(path)
        policy = policy_class(config).from_pretrained(path, config=config).eval()
        if (path / "policy_preprocessor.json").is_file():
            pre, _ = load_processors(policy.config, pretrained_path=str(path))
        else:
            if stats is None:
                stats = LeRobotDataset(
                    f"lerobot_o2o/{args.task}_expert", root=root, video_backend="pyav"
                ).meta.stats
            pre, _ = make_pre_post_processors(policy.config, stats)
        featurizer = Featurizer(policy, pre, 1, 0)
        cameras = policy.config.camera_keys
        size = policy.config.input_features[cameras[0]].shape[-1] if cameras else None
        env = make_policy_env(args.task, policy.config, size)  # what the policy reads, as deployed
        start = time.perf_counter()

        def act(obs, f=featurizer):
            return f.act(f.lerobot_batch(obs))

        result = evaluate(env, act, args.episodes, args.eval_seed)
        env.close()
        row = {
            **wanted,
            "success": result.success,
            "success_any": result.success_any,
            "mean_return": result.mean_return,
            "updates": int(policy.num_updates),
            "seconds": round(time.perf_counter() - start, 1),
        }
        results["rows"][key] = row
        write_json(out, results)  # written beside and renamed: never half-written
        print(key, row, flush=True)
    print(out)


if __name__ == "__main__":
    main()
