"""Ship a trained policy into ``models/<name>/``: the run's LeRobot policy folder (weights, processors, model
card), its resolved config and provenance, and two more evaluations appended to the card.

    python benchmarks/ship_policy.py --run outputs/benchmark/pick_and_place/o2o_demo_rl_state/seed0 \\
        --name pick_and_place_state [--episodes 100] [--lerobot_episodes 20]

The evaluations: the trainer's own routine on ``--episodes`` episodes (reset seeds 100000+, so the first 20
are the run's own evaluation episodes; success at the final step, and the stages), and LeRobot's
``lerobot-eval`` (``pc_success``: success at any step of the episode). Both land in ``eval.json`` and in the
card. ``lerobot-o2o-hub --kind=policy --action=push --root=models/<name>`` then publishes it.
"""

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    sys.path.insert(0, str(ROOT))
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--run", type=Path, required=True, help="a finished lerobot-o2o-train output dir")
    parser.add_argument("--name", required=True, help="models/<name>, e.g. pick_and_place_state")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--lerobot_episodes", type=int, default=20)
    args = parser.parse_args()

    from lerobot.configs import PreTrainedConfig
    from lerobot.policies.factory import make_pre_post_processors as load_processors

    import lerobot_policy_o2o  # noqa: F401
    from lerobot_o2o.envs.configs import lerobot_env_args
    from lerobot_o2o.policies import policy_class
    from lerobot_o2o.rl.evaluate import evaluate, make_policy_env, run_lerobot_eval
    from lerobot_o2o.rl.observations import Featurizer
    from lerobot_o2o.utils.io import partial_path, replace_dir, write_json

    run, dest = args.run, ROOT / "models" / args.name
    config = json.loads((run / "train_config.json").read_text())
    task, eval_seed = config["task"], config["eval"]["seed"]
    policy_dir = run / "policy"
    pcfg = PreTrainedConfig.from_pretrained(policy_dir)
    policy = policy_class(pcfg).from_pretrained(policy_dir, config=pcfg).eval()
    pre, _ = load_processors(policy.config, pretrained_path=str(policy_dir))
    featurizer = Featurizer(policy, pre, 1, 0)
    cameras = policy.config.camera_keys
    size = policy.config.input_features[cameras[0]].shape[-1] if cameras else None
    envs = [make_policy_env(task, policy.config, size) for _ in range(min(args.episodes, 20))]
    try:
        result = evaluate(
            envs, lambda obs: featurizer.act(featurizer.lerobot_batch(obs)), args.episodes, eval_seed
        )
    finally:  # renderers closed while EGL is still loaded
        for env in envs:
            env.close()
    obs_flags = lerobot_env_args(json.loads((policy_dir / "config.json").read_text()))
    with tempfile.TemporaryDirectory() as tmp:
        lerobot = run_lerobot_eval(policy_dir, task, Path(tmp), args.lerobot_episodes, eval_seed, obs_flags)
    evaluation = {
        "run": str(run),
        "trainer_eval": {"episodes": args.episodes, "reset_seeds_from": eval_seed, **result.row()},
        "lerobot_eval": {k: lerobot[k] for k in ("pc_success", "avg_sum_reward", "n_episodes")},
    }
    evaluation["trainer_eval"].pop("per_episode")

    tmp = partial_path(dest)
    shutil.rmtree(tmp, ignore_errors=True)
    shutil.copytree(policy_dir, tmp)
    for name in ("train_config.json", "provenance.json"):
        if (run / name).exists():
            shutil.copy2(run / name, tmp / name)
    write_json(tmp / "eval.json", evaluation)
    stages = ", ".join(
        f"{k.removeprefix('stage_')} {v:.0%}" for k, v in result.row().items() if k.startswith("stage_")
    )
    from lerobot_o2o.rl.model_card import model_card  # the card, from the run's own logs

    rows = [json.loads(line) for line in (run / "eval.jsonl").read_text().splitlines()]
    origin = json.loads((run / "provenance.json").read_text()) if (run / "provenance.json").exists() else []
    (tmp / "README.md").write_text(model_card(config, rows, origin))
    card = (tmp / "README.md").read_text()
    card += (
        "\n## Evaluation of the shipped policy\n\n"
        f"- The trainer's evaluation on {args.episodes} episodes (reset seeds {eval_seed}+): "
        f"**{result.success:.0%}** success at the final step, {result.success_any:.0%} at any step; stages: "
        f"{stages}.\n"
        f"- `lerobot-eval` on {lerobot['n_episodes']} episodes (`--seed={eval_seed}`): "
        f"**{lerobot['pc_success']:.0f}%** `pc_success` (success at any step), "
        f"average return {lerobot['avg_sum_reward']:.2f}.\n"
        f"\nCopied from `{run}` by `benchmarks/ship_policy.py`; numbers in `eval.json`.\n"
    )
    (tmp / "README.md").write_text(card)
    replace_dir(tmp, dest)
    print(json.dumps(evaluation, indent=2))
    print(f"shipped {dest}")


if __name__ == "__main__":
    main()
