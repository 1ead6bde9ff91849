"""The main job (``make quickstart``): train a working policy from true state and one from the cameras,
and evaluate each with LeRobot. A few minutes on 2 CPU cores.

1. **The method, from true state.** O2O-TD3 with the shipped recipe (``configs/recipes/reach_state.json``:
   TD3+BC offline on the 10 shipped Reach demos, then online with hindsight goals, the better of the RL and
   the offline actor, and a Q-filtered BC term), with a cut online budget.
2. **The same method from the three cameras.** 10 Reach demos recorded at the pixel recipe's 64 px, then
   the shipped label-free pixel recipe (``configs/recipes/reach_pixels.json``) on the frozen features of the
   shipped CURL encoder (``encoders/reach_64_hindsight``, pretrained on non-expert frames without a
   simulator label), with a cut online budget.
3. **LeRobot's own evaluation.** ``lerobot-eval`` on each saved policy; its success rate is read from the
   ``eval_info.json`` it writes. The job fails if a policy does not work (below ``min_success``).

Everything goes to ``output_dir``; an existing one is replaced only with ``--overwrite=true``.
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from lerobot_o2o.errors import O2OError, OutputExistsError
from lerobot_o2o.scripts.cli import run_cli

ROOT = Path(__file__).resolve().parents[2]


@dataclass
class QuickstartConfig:
    task: str = "reach"  # the task the main job trains on
    state_config: str = "configs/recipes/reach_state.json"  # the shipped state recipe
    online_steps: int = 1000  # env steps online for the state policy (the recipe: 10000 on Reach)
    eval_episodes: int = 20  # episodes per evaluation, and for lerobot-eval
    min_success: float = 80.0  # lerobot-eval success (%) below which the job reports a failure
    pixels: bool = True  # also train and evaluate the pixel policy (step 2)
    pixel_config: str = "configs/recipes/reach_pixels.json"  # the shipped label-free pixel recipe
    pixel_encoder: str = "encoders/reach_64_hindsight"  # the shipped CURL encoder the recipe reads
    pixel_demos: str = "configs/data/record/reach_expert_64.json"  # the record config of the recipe's demos
    pixel_online_steps: int = 3000  # env steps online for the pixel policy (the recipe: 10000)
    seed: int = 0  # seeds everything
    output_dir: str = "outputs/quickstart"  # everything the job writes goes here
    overwrite: bool = False  # replace an existing output_dir (never without this flag)

    def __post_init__(self):
        for name in ("online_steps", "eval_episodes", "pixel_online_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name}={getattr(self, name)}: use 1 or more")
        if not 0.0 <= self.min_success <= 100.0:
            raise ValueError(f"--min_success={self.min_success}: a percentage in [0, 100]")


def run(cfg: QuickstartConfig) -> None:
    out = Path(cfg.output_dir)
    if out.exists() and any(out.iterdir()):
        if not cfg.overwrite:
            raise OutputExistsError(
                f"{out} already exists: pass --overwrite=true to replace it, or another --output_dir"
            )
        shutil.rmtree(out)
    start = time.perf_counter()
    from lerobot_o2o.envs.configs import lerobot_env_args
    from lerobot_o2o.rl.evaluate import run_lerobot_eval

    steps = 4 if cfg.pixels else 2
    print(f"[1/{steps}] O2O-TD3 from true state on {cfg.task} ({cfg.state_config})", flush=True)
    runs = {
        "state": _train(cfg, [f"--config_path={ROOT / cfg.state_config}"], out / "state", cfg.online_steps)
    }
    if cfg.pixels:
        demos = _record_demos(cfg, out / "datasets")
        print(f"[3/{steps}] O2O-TD3 from the cameras ({cfg.pixel_config}, {cfg.pixel_encoder})", flush=True)
        runs["pixels"] = _train(
            cfg,
            [
                f"--config_path={ROOT / cfg.pixel_config}",
                f"--policy.encoder_path={ROOT / cfg.pixel_encoder}",
                f"--dataset.root={demos}",
            ],
            out / "pixels",
            cfg.pixel_online_steps,
        )

    print(f"[{steps}/{steps}] lerobot-eval on each policy ({cfg.eval_episodes} episodes)", flush=True)
    scores = {}
    for name, run_dir in runs.items():
        policy = json.loads((run_dir / "policy" / "config.json").read_text())
        overall = run_lerobot_eval(
            run_dir / "policy",
            cfg.task,
            out / f"{name}_lerobot_eval",
            cfg.eval_episodes,
            cfg.seed,
            lerobot_env_args(policy),
        )
        scores[name] = float(overall["pc_success"])

    print(f"\nquickstart done in {time.perf_counter() - start:.0f} s")
    for name, run_dir in runs.items():
        rows = [json.loads(line) for line in (run_dir / "eval.jsonl").read_text().splitlines()]
        print(f"  {name} policy, success by online env step: {_curve(rows)}")
        print(f"    lerobot-eval ({cfg.eval_episodes} episodes): {scores[name]:.0f}% success")
        print(f"    policy (LeRobot format): {run_dir / 'policy'}")
        print(f"    eval log and curve: {run_dir / 'eval.csv'}, {run_dir / 'learning_curve.png'}")
        print(f"    lerobot-eval videos: {out / f'{name}_lerobot_eval' / 'videos'}")
    failed = {name: score for name, score in scores.items() if score < cfg.min_success}
    if failed:
        raise QuickstartFailed(
            ", ".join(
                f"the {name} policy scored {score:.0f}% in lerobot-eval, below {cfg.min_success:.0f}%: "
                f"see {runs[name] / 'eval.csv'}"
                for name, score in failed.items()
            )
        )


class QuickstartFailed(O2OError):
    """The main job ran, but a policy does not work."""


def _curve(rows: list[dict]) -> str:
    return ", ".join(f"{r['env_step']}: {r['success']:.0%}" for r in rows)


def _train(cfg: QuickstartConfig, args: list[str], out: Path, online_steps: int) -> Path:
    import draccus

    import lerobot_policy_o2o  # noqa: F401  (the LeRobot configs)
    from lerobot_o2o.rl.trainer import TrainConfig, train

    tcfg = draccus.parse(
        TrainConfig,
        args=[
            *args,
            f"--online_steps={online_steps}",
            f"--eval.episodes={cfg.eval_episodes}",
            f"--checkpoint_every={online_steps}",
            f"--seed={cfg.seed}",
            f"--output_dir={out}",
        ],
    )
    return train(tcfg)


def _record_demos(cfg: QuickstartConfig, root: Path) -> Path:
    """The pixel recipe's 10 expert demos (its record config: 64 px, where the shipped datasets are 100 px),
    recorded under ``root``."""
    import draccus

    from lerobot_o2o.scripts import record as record_cli

    rcfg = draccus.parse(
        record_cli.RecordConfig, config_path=ROOT / cfg.pixel_demos, args=[f"--seed={cfg.seed}"]
    )
    rcfg.dataset.root = str(root / Path(rcfg.dataset.root).name)
    print(f"[2/4] {rcfg.num_episodes} expert demos at {rcfg.image_size} px for the pixel recipe", flush=True)
    record_cli.run(rcfg)
    return Path(rcfg.dataset.root)


def main(args: list[str] | None = None) -> None:
    run_cli("lerobot-o2o-quickstart", QuickstartConfig, run, args)


if __name__ == "__main__":
    main()
