"""Does the offline phase keep what the demos teach? Success at the end of the offline phase, per variant.

    python benchmarks/offline_phase.py [--task reach] [--obs state] [--seeds 0 1] [--offline-steps 5000]
    python benchmarks/offline_phase.py --task pick_and_place --method o2o_demo_rl --variants bc method \
        --offline-steps 2000 --eval-episodes 100

Variants (each a config of the same trainer; online_steps=0, so only the offline phase runs):
  bc            pure behaviour cloning (alpha = 0: the actor loss is the BC term alone) — the reference
  td3bc_paper   TD3+BC as in the paper: alpha 2.5, lambda = alpha / mean|Q|, no floor
  td3bc_floorN  the same with mean|Q| floored at N in lambda (the deviation this project ships)
  o2o           the shipped O2O-TD3 defaults, unchanged (what the o2o benchmark cell's offline phase runs)
  o2o_privileged_critic  the same with policy.privileged_critic (the critics also read the true goal; sim only)
  method        with --method M: the benchmark cell's own offline phase (configs/paper/methods/ or trials/M.json on the task's
                config), and every other variant is applied on top of that config (so ``bc`` is pure BC on
                the method's inputs, without hindsight goals: the reference its end of offline must reach)
  method_no_her the method without hindsight relabelling offline (with --method)
  bc_her        pure BC on the method's inputs with its hindsight goals: what cloning relabelled demos does
  method_actor_recorded     the method with policy.trials.actor_recorded_goals (hindsight goals for the critics only)
  method_actor_recorded_bc  the same with policy.trials.offline_alpha 0: the actor clones offline, the critics learn
  method_bc_actor  the method with policy.separate_bc_actor (IBRL: a pure-BC actor beside the TD3+BC one;
                   the shipped o2o_demo_rl has it: these three are measured with --method o2o_demo_rl_single_actor)
  method_bc_actor_pessimistic  the same, the two actions compared by the min over the critics
  method_bc_actor_margin1  the same, the RL action only where mean - 1 std (over the critics) of its
                           advantage over the BC action is positive
Writes benchmarks/results/offline_phase_<task>_<obs>.json (resumable: finished cells are skipped); pixel cells
are keyed ``<encoder folder name>/<variant>/seed<k>``, e.g. ``--obs pixels --encoder outputs/encoders/reach_expert``;
``--eval-episodes N`` other than 20 appends ``/eval<N>`` (20 episodes resolve 5 points; 100 tell 10% from 15%), and
``--offline-steps N`` other than the base config's own inserts ``/offline<N>`` before it.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
from pathlib import Path

VARIANTS = {
    "bc": {"alpha": 0.0},
    "td3bc_paper": {"alpha": 2.5, "q_scale_floor": 0.0},
    "td3bc_floor10": {"alpha": 2.5, "q_scale_floor": 10.0},
    "td3bc_floor50": {"alpha": 2.5, "q_scale_floor": 50.0},
    "o2o": {},
    "o2o_privileged_critic": {"privileged_critic": True},
    "method": {},
    # diagnostics of the method's offline phase: without hindsight goals, and BC under its hindsight goals
    "method_no_her": {"her_ratio": 0.0},
    "bc_her": {"alpha": 0.0},
    # the method with the actor at the recorded goals (hindsight for the critics only), then also on BC alone
    "method_actor_recorded": {"trials.actor_recorded_goals": True},
    "method_actor_recorded_bc": {"trials.actor_recorded_goals": True, "trials.offline_alpha": 0.0},
    # IBRL's pair: a second actor trained by pure BC beside the TD3+BC one, acting with the better of them
    "method_bc_actor": {"separate_bc_actor": True},
    "method_bc_actor_pessimistic": {"separate_bc_actor": True, "trials.best_of_actors_pessimistic": True},
    # ... the RL action only where the critics' lower bound on its advantage is positive
    "method_bc_actor_margin1": {"separate_bc_actor": True, "best_of_actors_margin": 1.0},
}
# pure BC clones the demos' own goals: hindsight goals would relabel what it imitates
PURE_BC = {
    "her_ratio": 0.0,
    "best_of_actors": False,
    "separate_bc_actor": False,
    "best_of_actors_margin": 0.0,
}


def run_cell(
    task: str,
    obs: str,
    variant: str,
    seed: int,
    offline_steps: int,
    encoder: str | None,
    episodes: int,
    method: str | None = None,
    torch_threads: int = 0,
) -> dict:
    import draccus

    import lerobot_policy_o2o  # noqa: F401
    from lerobot_o2o.bench.cells import compose
    from lerobot_o2o.rl.trainer import DatasetConfig, EvalConfig, TrainConfig, train
    from lerobot_o2o.utils.io import write_json

    out = Path(tempfile.mkdtemp(prefix="offline_phase_"))
    if method is None:
        cfg = TrainConfig(
            task=task,
            dataset=DatasetConfig(repo_id=f"lerobot_o2o/{task}_expert", root=f"datasets/{task}_expert"),
        )
        cfg.policy.encoder_path = encoder if obs == "pixels" else None
    else:
        write_json(out / "config.json", compose(task, method, obs))
        cfg = draccus.parse(TrainConfig, args=[f"--config_path={out / 'config.json'}"])
    cfg.online_steps, cfg.seed, cfg.eval, cfg.output_dir = (
        0,
        seed,
        EvalConfig(episodes=episodes),
        str(out / "run"),
    )
    cfg.policy.offline_steps = offline_steps
    cfg.torch_threads = torch_threads
    overrides = VARIANTS[variant] | (PURE_BC if method is not None and variant == "bc" else {})
    for k, v in overrides.items():  # ("trials.x": a field of the experimental switches)
        setattr(cfg.policy.trials if k.startswith("trials.") else cfg.policy, k.removeprefix("trials."), v)
    run = train(cfg)
    row = json.loads((run / "eval.jsonl").read_text().splitlines()[0])
    shutil.rmtree(out, ignore_errors=True)
    return {
        "success": row["success"],
        "success_any": row["success_any"],
        **{k: v for k, v in row.items() if k.startswith("stage_")},
        "offline_steps": offline_steps,
        "eval_episodes": episodes,
    }


def base_offline_steps(task: str, obs: str, method: str | None) -> int:
    """The offline phase's length in the config the cells start from (the method's, else the trainer's)."""
    from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config

    if method is None:
        return O2OTD3Config.offline_steps
    from lerobot_o2o.bench.cells import compose

    return compose(task, method, obs)["policy"].get("offline_steps", O2OTD3Config.offline_steps)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="reach")
    parser.add_argument("--obs", default="state", choices=["state", "pixels"])
    parser.add_argument("--encoder", default=None, help="pretrained encoder folder (pixels)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument(
        "--offline-steps", type=int, default=None, help="updates (default: the base config's own)"
    )
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS))
    parser.add_argument(
        "--method",
        default=None,
        help="a method (configs/paper/methods/ or configs/trials/) as the base config",
    )
    parser.add_argument("--eval-episodes", type=int, default=20, help="evaluation episodes per cell")
    parser.add_argument(
        "--torch-threads", type=int, default=0, help="0: the trainer's choice; 1 beside another run"
    )
    args = parser.parse_args()
    base_steps = base_offline_steps(args.task, args.obs, args.method)
    if args.offline_steps is None:
        args.offline_steps = base_steps
    path = Path(f"benchmarks/results/offline_phase_{args.task}_{args.obs}.json")
    # pixel cells are keyed by their encoder too: the same variant on two encoders is two cells
    prefix = f"{Path(args.encoder).name}/" if args.obs == "pixels" and args.encoder else ""
    prefix += f"{args.method}/" if args.method else ""
    suffix = "" if args.eval_episodes == 20 else f"/eval{args.eval_episodes}"
    # a budget other than the base config's own is another cell: ``/offline<N>`` keeps the two apart
    if args.offline_steps != base_steps:
        suffix = f"/offline{args.offline_steps}{suffix}"
    results = json.loads(path.read_text()) if path.exists() else {}
    from lerobot_o2o.utils.io import write_json  # lazily, like the trainer: --help stays fast

    for variant in args.variants:
        for seed in args.seeds:
            key = f"{prefix}{variant}/seed{seed}{suffix}"
            if key in results:
                continue
            results[key] = run_cell(
                args.task,
                args.obs,
                variant,
                seed,
                args.offline_steps,
                args.encoder,
                args.eval_episodes,
                args.method,
                args.torch_threads,
            )
            write_json(path, results)
            print(key, results[key], flush=True)
    print(f"\n| variant | success at the end of the offline phase ({args.task}, {args.obs}) |\n|---|---|")
    for variant in args.variants:
        keys = [f"{prefix}{variant}/seed{s}{suffix}" for s in args.seeds]
        vals = [results[k]["success"] for k in keys if k in results]
        print(f"| {prefix}{variant} | {', '.join(f'{v:.0%}' for v in vals)} |")


if __name__ == "__main__":
    main()
