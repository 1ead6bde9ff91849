"""Diagnostics behind the README's O2O-TD3 notes (Reach, state observations), in one run (~2 min):

1. normalisation: the end-of-offline policy acts online for 500 steps; its states normalised with the
   demos' raw std vs the floored std (``state_std_floor``): the largest and median |x| per dimension;
2. the offline critic at the demos' goal states (reward 0): Q(s, pi(s)), Q(s, a_demo), and the share of
   200 uniformly random actions per state that score above pi(s);
3. the gradient norms of the critic and actor losses on a 50/50 demo/online batch (the clip is 10).

    python experiments/critic_probe.py   # -> benchmarks/results/reach/critic_probe.json

The committed critic_probe.json predates the current O2O defaults (its offline phase ran with alpha 2.5);
the 500 online steps act greedily, so the anchor and the random actions play no part in it.
"""

import json
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    sys.path.insert(0, str(ROOT))
    import draccus

    import lerobot_policy_o2o  # noqa: F401
    from lerobot_o2o.rl.trainer import TrainConfig, Trainer

    out_dir = ROOT / "outputs" / "critic_probe"
    cfg = draccus.parse(
        TrainConfig,
        args=[f"--config_path={ROOT / 'configs/paper/tasks/reach_state.json'}", f"--output_dir={out_dir}"],
    )
    cfg.dataset.root = str(ROOT / "datasets" / "reach_expert")
    tr = Trainer(cfg)
    tr.load_demos()
    tr.run_offline()
    p, buf = tr.policy, tr.buffer
    result = {"offline_updates": tr.t}

    # 1. normalisation of online states, raw std vs floored
    stats = tr.dataset.meta.stats["observation.state"]
    mean, raw_std = np.asarray(stats["mean"]), np.asarray(stats["std"])
    floored = np.maximum(raw_std, p.config.state_std_floor)
    raw_states = []
    obs, _ = tr.evals.envs[0].reset(seed=12345)
    for step in range(500):
        batch = tr.featurizer.lerobot_batch(obs)
        obs, *_, terminated, truncated, _ = tr.evals.envs[0].step(tr.featurizer.act(batch)[0])
        raw_states.append(obs["agent_pos"])
        if terminated or truncated:
            obs, _ = tr.evals.envs[0].reset(seed=12345 + step)
    raw_states = np.stack(raw_states)
    for name, std in (("raw_std", raw_std), ("floored_std", floored)):
        z = np.abs((raw_states - mean) / (std + 1e-8))
        result[f"online_state_abs_normalised_{name}"] = {
            "max": np.round(z.max(0), 1).tolist(),
            "median": np.round(np.median(z, 0), 2).tolist(),
        }

    # 2. the offline critic at the demos' goal states
    idx = np.flatnonzero(buf.rewards[: buf.size] == 0)[::5]
    obs_f = torch.as_tensor(
        np.concatenate(
            [buf.features[buf.obs_idx[idx], 0].astype(np.float32), buf.states[buf.obs_idx[idx]]], 1
        )
    )
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():
        q_pi = torch.min(*p.critic(obs_f, p.actor(obs_f)))
        q_demo = torch.min(*p.critic(obs_f, torch.as_tensor(buf.actions[idx])))
        rnd = torch.rand(len(idx), 200, 4, generator=gen) * 2 - 1
        q_rnd = torch.stack([torch.min(*p.critic(obs_f, rnd[:, k])) for k in range(200)], 1)
    result["goal_states"] = {
        "n": len(idx),
        "q_pi": round(q_pi.mean().item(), 3),
        "q_demo_action": round(q_demo.mean().item(), 3),
        "q_random_action_mean": round(q_rnd.mean().item(), 3),
        "share_random_above_pi": round((q_rnd > q_pi[:, None]).float().mean().item(), 3),
    }

    # 3. gradient norms (online data: the 500 steps above are not in the buffer; a demo-only batch)
    b = buf.sample(256, np.random.default_rng(0), "cpu")
    p.num_updates.fill_(0)  # an actor update
    loss, _ = p.td3_loss(b, p.config.offline_steps + 1)  # (the stored features as they are)
    tr.optimizer.zero_grad()
    loss.backward()
    norm = lambda mod: torch.norm(torch.stack([q.grad.norm() for q in mod.parameters()])).item()  # noqa: E731
    result["grad_norms"] = {
        "critic": round(norm(p.critic), 3),
        "actor": round(norm(p.actor), 4),
        "clip": 10.0,
    }
    tr.close()

    dest = ROOT / "benchmarks" / "results" / "reach" / "critic_probe.json"
    from lerobot_o2o.utils.io import write_json

    write_json(dest, result)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
