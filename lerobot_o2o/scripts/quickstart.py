"""The main job on the shipped default (``make quickstart``): pretrain → offline → online → evaluate, on Reach.

On the shipped 10 Reach expert demos (``datasets/reach_expert``), with budgets cut so the whole job takes a
few minutes on 2 CPU cores:

1. pretrain a CURL encoder on the demos' three views (``lerobot-o2o-pretrain``);
2. train O2O-TD3 on its frozen features: TD3+BC offline, the scheduled transition, TD3 online
   (``lerobot-o2o-train``);
3. evaluate the saved LeRobot policy with LeRobot's own ``lerobot-eval``;

then print where the results and plots are. The full-budget runs are ``configs/o2o/<task>.json``.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from lerobot_o2o.scripts.cli import run_cli


@dataclass
class QuickstartConfig:
    task: str = "reach"  # the small task the main job runs on
    pretrain_updates: int = 300  # CURL updates (the full recipe: 1600)
    offline_steps: int = 2000  # TD3+BC updates on the demos (full: 5000)
    transition_steps: int = 2000  # the bc_weight / exploration hand-over (full: 5000)
    online_steps: int = 3000  # env steps online (full: 10000 on Reach)
    eval_every: int = 1000  # env steps between evaluations
    eval_episodes: int = 10  # episodes per evaluation (and for lerobot-eval)
    seed: int = 0  # seeds everything
    output_dir: str = "outputs/quickstart"  # everything the job writes goes here (replaced on each run)


def run(cfg: QuickstartConfig) -> None:
    import lerobot_policy_o2o  # noqa: F401  (the LeRobot configs)
    from lerobot_o2o.rl.trainer import DatasetConfig, EvalConfig, TrainConfig, train
    from lerobot_o2o.scripts import pretrain as pretrain_cli

    out = Path(cfg.output_dir)
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    start = time.perf_counter()
    dataset = DatasetConfig(repo_id=f"lerobot_o2o/{cfg.task}_expert", root=f"datasets/{cfg.task}_expert")

    print(f"[1/3] pretraining a CURL encoder on {dataset.root} ({cfg.pretrain_updates} updates)", flush=True)
    pcfg = pretrain_cli.PretrainConfig(
        dataset=pretrain_cli.DatasetInputConfig(repo_id=dataset.repo_id, root=dataset.root),
        output_dir=str(out / "encoder"),
    )
    pcfg.curl.updates, pcfg.curl.seed = cfg.pretrain_updates, cfg.seed
    encoder = pretrain_cli.run(pcfg)

    print("[2/3] O2O-TD3: offline TD3+BC -> scheduled transition -> online TD3", flush=True)
    tcfg = TrainConfig(
        task=cfg.task,
        dataset=dataset,
        online_steps=cfg.online_steps,
        seed=cfg.seed,
        eval=EvalConfig(every=cfg.eval_every, episodes=cfg.eval_episodes),
        checkpoint_every=cfg.online_steps,
        output_dir=str(out / "o2o"),
    )
    tcfg.policy.encoder_path = str(encoder)
    tcfg.policy.offline_steps, tcfg.policy.transition_steps = cfg.offline_steps, cfg.transition_steps
    tcfg.policy.device = "cpu"
    run_dir = train(tcfg)

    print("[3/3] evaluating the saved policy with lerobot-eval", flush=True)
    lerobot_eval = Path(sys.executable).parent / "lerobot-eval"
    proc = subprocess.run(
        [
            str(lerobot_eval),
            f"--policy.path={run_dir / 'policy'}",
            "--env.type=o2o_fetch",
            f"--env.task={cfg.task}",
            f"--eval.n_episodes={cfg.eval_episodes}",
            "--eval.batch_size=1",
            "--policy.device=cpu",
            f"--seed={cfg.seed}",
            f"--output_dir={out / 'lerobot_eval'}",
        ],
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"lerobot-eval failed: {proc.stderr.strip().splitlines()[-1]}")
    match = re.search(r"'pc_success': ([0-9.]+)", proc.stdout + proc.stderr)
    lerobot_success = float(match.group(1)) if match else float("nan")

    rows = [json.loads(line) for line in (run_dir / "eval.jsonl").read_text().splitlines()]
    print(
        f"\nquickstart done in {time.perf_counter() - start:.0f} s ({cfg.task}, budgets cut for a quick run)"
    )
    print(
        "  success at the final step, by online env step: "
        + ", ".join(f"{r['env_step']}: {r['success']:.0%}" for r in rows)
    )
    print(f"  lerobot-eval ({cfg.eval_episodes} episodes, any-step success): {lerobot_success:.0f}%")
    print(f"  encoder:        {encoder}")
    print(f"  eval log:       {run_dir / 'eval.csv'}")
    print(f"  learning curve: {run_dir / 'learning_curve.png'}")
    print(f"  policy:         {run_dir / 'policy'}  (LeRobot format: from_pretrained / lerobot-eval)")
    print(f"  lerobot-eval:   {out / 'lerobot_eval'} (videos)")


def main(args: list[str] | None = None) -> None:
    run_cli("lerobot-o2o-quickstart", QuickstartConfig, run, args)


if __name__ == "__main__":
    main()
