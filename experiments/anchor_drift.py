"""Does fine-tuning the encoder online break the anchor? (Reach, pixels; a few minutes per checkpoint.)

With ``finetune_encoder`` the critic keeps training the encoder online, and the anchor (the frozen
end-of-offline actor, ``anchor_offline_actor``) reads the *current* encoder's features: its weights are
frozen, its input is not. This probe takes the policy saved at the end of the offline phase (the reference)
and policies saved later in the same run, and for each later one measures, on the states the reference
visits in the trainer's evaluation episodes (fixed seeds, deterministic actions) and on the demos' states:

- ``feature_change``: ||enc_k(x) - enc_0(x)|| / ||enc_0(x)||, the encoder's drift;
- ``anchor_vs_reference``: ||pi_off(enc_k(x)) - pi_0(enc_0(x))||, how far the anchor's BC target has moved
  through the encoder alone (pi_off has pi_0's weights);
- ``actor_vs_reference`` and ``actor_vs_anchor``: the learning actor against both;
- ``success`` of the learning policy and ``anchor_success`` of pi_off on the current encoder (its own
  evaluation episodes, the trainer's seeds): whether the anchor still knows the task.

    python experiments/anchor_drift.py --reference RUN/checkpoint/policy --policies step1000 step2000 \
        --name t2k_seed2     # -> benchmarks/results/reach/anchor_drift/<name>.json
"""

import argparse
import json
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    sys.path.insert(0, str(ROOT))
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--reference", type=Path, required=True, help="policy folder at the end of offline")
    parser.add_argument("--policies", type=Path, nargs="+", required=True, help="later policy folders")
    parser.add_argument("--labels", nargs="*", help="one per --policies (default: the folder names)")
    parser.add_argument("--dataset_root", type=Path, default=ROOT / "datasets" / "reach_expert")
    parser.add_argument("--repo_id", default="lerobot_o2o/reach_expert")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--eval_seed", type=int, default=100_000)
    parser.add_argument("--name", required=True)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    labels = args.labels or [p.name for p in args.policies]
    if len(labels) != len(args.policies):
        parser.error("--labels needs one label per --policies folder")
    torch.set_num_threads(args.threads)

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    import lerobot_policy_o2o  # noqa: F401
    from lerobot_o2o.envs.fetch import MAX_EPISODE_STEPS
    from lerobot_o2o.policies import make_pre_post_processors
    from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy
    from lerobot_o2o.rl.evaluate import evaluate, make_policy_env
    from lerobot_o2o.rl.observations import Featurizer
    from lerobot_o2o.utils.io import write_json

    dataset = LeRobotDataset(args.repo_id, root=args.dataset_root, video_backend="pyav")

    def load(path: Path):
        policy = O2OTD3Policy.from_pretrained(path).eval()
        if not policy.config.uses_pixels or not policy.config.finetune_encoder:
            sys.exit(f"{path}: this probe is about fine-tuned pixel encoders (finetune_encoder: true)")
        pre, _ = make_pre_post_processors(policy.config, dataset.meta.stats)
        return policy, Featurizer(policy, pre, 1, 0)

    ref, ref_feat = load(args.reference)
    size = dataset.meta.features[ref.config.camera_keys[0]]["shape"][0]
    env = make_policy_env("reach", ref.config, size)

    # the states the reference visits in the evaluation episodes, and the demos' states; every policy of a
    # run normalises with the same dataset statistics, so the reference's preprocessor serves them all
    visited = []
    for i in range(args.episodes):
        obs, _ = env.reset(seed=args.eval_seed + i)
        for _ in range(MAX_EPISODE_STEPS):
            visited.append(ref_feat.lerobot_batch(obs))
            obs, *_ = env.step(ref_feat.act(visited[-1])[0])
    keys = [k for k in visited[0] if isinstance(visited[0][k], torch.Tensor)]
    demo_raw = {
        k: torch.stack([dataset[i][k] for i in range(dataset.num_frames)]) for k in ref.config.input_features
    }
    sets = {
        "eval_states": {k: torch.cat([b[k] for b in visited]) for k in keys},
        "demo_states": ref_feat.preprocessor(demo_raw),
    }
    with torch.no_grad():
        reference = {name: ref.observation_features(batch) for name, batch in sets.items()}
        ref_actions = {name: ref.actor(f) for name, f in reference.items()}

    def act_with(policy, net):
        # a deterministic controller: one of the policy's actor networks on the policy's current encoder
        def act(obs):
            with torch.no_grad():
                return net(policy.observation_features(ref_feat.lerobot_batch(obs))).cpu().numpy()

        return act

    rows = []
    for label, path in [("reference", args.reference), *zip(labels, args.policies, strict=True)]:
        policy, _ = load(path)
        row = {"label": label, "path": str(path), "updates": int(policy.num_updates)}
        # before the first online update the anchor is not set yet: the actor is its own reference
        anchor = policy.actor_offline if bool(policy.anchor_set) else policy.actor
        for name, batch in sets.items():
            with torch.no_grad():
                f = policy.observation_features(batch)
                a, pi_off = policy.actor(f), anchor(f)
            ref_f, ref_a = reference[name], ref_actions[name]
            row[name] = {
                "feature_change": float(((f - ref_f).norm(dim=-1) / ref_f.norm(dim=-1)).mean()),
                "anchor_vs_reference": float((pi_off - ref_a).norm(dim=-1).mean()),
                "actor_vs_reference": float((a - ref_a).norm(dim=-1).mean()),
                "actor_vs_anchor": float((a - pi_off).norm(dim=-1).mean()),
            }
        row["success"] = evaluate(env, act_with(policy, policy.actor), args.episodes, args.eval_seed).success
        row["anchor_success"] = evaluate(env, act_with(policy, anchor), args.episodes, args.eval_seed).success
        rows.append(row)
        print(json.dumps(row), flush=True)

    out = ROOT / "benchmarks" / "results" / "reach" / "anchor_drift" / f"{args.name}.json"
    meta = {"command": " ".join(sys.argv), "episodes": args.episodes, "eval_seed": args.eval_seed}
    write_json(out, {**meta, "rows": rows})  # written beside and renamed: never half-written
    print(out)


if __name__ == "__main__":
    main()
