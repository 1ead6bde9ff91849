"""What breaks in the first online steps of O2O on Reach (state observations), traced (~4 min):

the end-of-offline actor (pi_off) is kept frozen beside the learning one; every ``--every`` online env steps
the learning actor is evaluated (20 deterministic episodes, the trainer's eval seeds) and these are logged:

- success at the final step / at any step, mean final gripper-to-goal distance (cm);
- mean |action| (xyz) and the share of saturated xyz components (|a| > 0.95) over the eval steps, mean |gripper
  action| and the final finger opening (cm; Reach's demos keep the fingers closed);
- ||pi(s) - pi_off(s)|| on the eval states, and on the demo states (where the BC term anchors the actor);
- from the update just before: lambda, mean Q, BC mse.

    python experiments/handover_probe.py                     # the defaults (configs/paper/tasks/reach_state.json)
    python experiments/handover_probe.py --name ln -- --policy.critic_layer_norm=true
    # -> benchmarks/results/reach/handover_probe/<name>.json
"""

import argparse
import copy
import json
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    sys.path.insert(0, str(ROOT))
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--name", default="defaults")
    parser.add_argument("--online_steps", type=int, default=2000)
    parser.add_argument("--every", type=int, default=250)
    parser.add_argument("--seed", type=int, default=0)
    args, extra = parser.parse_known_args()
    extra = [a for a in extra if a != "--"]

    import draccus

    import lerobot_policy_o2o  # noqa: F401
    from lerobot_o2o.envs.fetch import MAX_EPISODE_STEPS
    from lerobot_o2o.rl.trainer import TrainConfig, Trainer

    out_dir = ROOT / "outputs" / "handover_probe" / f"{args.name}_seed{args.seed}"
    cfg = draccus.parse(
        TrainConfig,
        args=[
            f"--config_path={ROOT / 'configs/paper/tasks/reach_state.json'}",
            f"--output_dir={out_dir}",
            f"--seed={args.seed}",
            f"--online_steps={args.online_steps}",
            f"--eval.every={10**9}",  # the probe evaluates itself
            f"--checkpoint_every={10**9}",
            *extra,
        ],
    )
    cfg.dataset.root = str(ROOT / "datasets" / "reach_expert")
    tr = Trainer(cfg)
    tr.load_demos()
    tr.run_offline()
    p = tr.policy
    actor_off = copy.deepcopy(p.actor).requires_grad_(False)
    demo_ids = np.flatnonzero(tr.buffer.is_demo[: tr.buffer.size])
    demo_obs = torch.as_tensor(tr.buffer.states[tr.buffer.obs_idx[demo_ids]])  # state mode: obs = the state

    rows = []
    last_info: dict[str, float] = {}
    update = tr.update

    def traced_update(t):
        info = update(t)
        if "lambda" in info:
            last_info.update(info)
        return info

    tr.update = traced_update

    def probe() -> dict:
        final, anytime, dist, act_abs, sat, dev, grip_act, width = [], [], [], [], [], [], [], []
        for i in range(cfg.eval.episodes):
            obs, info = tr.evals.envs[0].reset(seed=cfg.eval.seed + i)
            hit = False
            for _ in range(MAX_EPISODE_STEPS):
                batch = tr.featurizer.lerobot_batch(obs)
                feats = p.observation_features(batch)
                a = p.act(feats)
                dev.append(float((a - actor_off(feats)).norm()))
                a = a[0].numpy()
                act_abs.append(np.abs(a[:3]).mean())
                sat.append((np.abs(a[:3]) > 0.95).mean())
                grip_act.append(abs(a[3]))
                obs, _, terminated, truncated, info = tr.evals.envs[0].step(a)
                hit |= bool(info["is_success"])
                if terminated or truncated:
                    break
            s = tr.evals.envs[0].unwrapped.state
            final.append(bool(info["is_success"]))
            anytime.append(hit)
            dist.append(100 * float(np.linalg.norm(s.gripper_pos - s.goal_pos)))
            width.append(100 * s.finger_width)
        row = {
            "env_step": tr.env_steps,
            "success": float(np.mean(final)),
            "success_any": float(np.mean(anytime)),
            "final_dist_cm": round(float(np.mean(dist)), 2),
            "mean_abs_action_xyz": round(float(np.mean(act_abs)), 3),
            "saturated_share": round(float(np.mean(sat)), 3),
            "dev_from_offline_eval": round(float(np.mean(dev)), 3),
            "mean_abs_gripper_action": round(float(np.mean(grip_act)), 3),
            "final_finger_width_cm": round(float(np.mean(width)), 2),
            **{
                k: round(v, 4)
                for k, v in last_info.items()
                if k in ("lambda", "q_mean", "bc_mse", "critic_loss")
            },
        }
        with torch.no_grad():
            row["dev_from_offline_demo"] = round(
                float((p.actor(demo_obs) - actor_off(demo_obs)).norm(dim=-1).mean()), 3
            )
        print(json.dumps(row), flush=True)
        return row

    rows.append(probe())
    total = cfg.online_steps
    for stop in range(args.every, total + 1, args.every):
        cfg.online_steps = stop
        tr.run_online()
        rows.append(probe())
    res_dir = ROOT / "benchmarks" / "results" / "reach" / "handover_probe"
    res_dir.mkdir(parents=True, exist_ok=True)
    pc = p.config
    resolved = {
        k: getattr(pc, k) for k in ("alpha", "anchor_offline_actor", "random_action_prob", "q_scale_floor")
    }
    out = {"name": args.name, "seed": args.seed, "flags": extra, "policy": resolved, "rows": rows}
    from lerobot_o2o.utils.io import write_json

    write_json(res_dir / f"{args.name}_seed{args.seed}.json", out)
    print(f"wrote {res_dir / f'{args.name}_seed{args.seed}.json'}")


if __name__ == "__main__":
    main()
