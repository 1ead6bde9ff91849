"""The main job (``make quickstart``): train a working policy, evaluate it with LeRobot, then demo the pixel
pipeline. A few minutes on 2 CPU cores.

1. **The method, from true state.** O2O-TD3 with the shipped recipe (``configs/recipes/reach_state.json``:
   TD3+BC offline on the 10 shipped Reach demos, then online with hindsight goals, the better of the RL and
   the offline actor, and a Q-filtered BC term), with a cut online budget.
2. **LeRobot's own evaluation.** ``lerobot-eval`` on the saved policy; its success rate is read from the
   ``eval_info.json`` it writes. The job fails if the policy does not work (below ``min_success``).
3. **The pixel pipeline, as a demo.** A CURL encoder pretrained briefly on the demos' three camera views and
   O2O-TD3 on its frozen features, with budgets far below what learns from pixels: it shows every stage
   runs (record → pretrain → train → evaluate), not the method's pixel results (docs/benchmarks.md).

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
    state_config: str = "configs/recipes/reach_state.json"  # the shipped recipe's training config
    online_steps: int = 2000  # env steps online for the state policy (the recipe: 10000 on Reach)
    eval_episodes: int = 20  # episodes per evaluation, and for lerobot-eval
    min_success: float = 80.0  # lerobot-eval success (%) below which the job reports a failure
    pixels: bool = True  # also run the pixel-pipeline demo (step 3)
    pixel_pretrain_updates: int = 30  # CURL updates in the demo (a real encoder: 1600)
    pixel_offline_steps: int = 500  # offline updates in the demo (the paper: 5000)
    pixel_online_steps: int = 1000  # online env steps in the demo (the paper's Reach budget: 10000+)
    seed: int = 0  # seeds everything
    output_dir: str = "outputs/quickstart"  # everything the job writes goes here
    overwrite: bool = False  # replace an existing output_dir (never without this flag)

    def __post_init__(self):
        for name in ("online_steps", "eval_episodes", "pixel_pretrain_updates", "pixel_online_steps"):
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
    steps = 3 if cfg.pixels else 2

    print(f"[1/{steps}] O2O-TD3 from true state on {cfg.task} ({cfg.state_config})", flush=True)
    state_run = _train(
        cfg, [f"--config_path={ROOT / cfg.state_config}"], out / "state", cfg.online_steps, cfg.eval_episodes
    )

    print(f"[2/{steps}] lerobot-eval on the trained policy ({cfg.eval_episodes} episodes)", flush=True)
    from lerobot_o2o.rl.evaluate import run_lerobot_eval

    overall = run_lerobot_eval(
        state_run / "policy",
        cfg.task,
        out / "state_lerobot_eval",
        cfg.eval_episodes,
        cfg.seed,
        ("--env.obs_type=state",),
    )
    success = float(overall["pc_success"])

    pixel_run = encoder = None
    if cfg.pixels:
        print(f"[3/{steps}] demo of the pixel pipeline (budgets far below what learns)", flush=True)
        encoder = _pretrain(cfg, out / "pixels_encoder")
        pixel_run = _train(
            cfg,
            [
                f"--config_path={ROOT / 'configs' / 'paper' / 'tasks' / f'{cfg.task}_pixels.json'}",
                f"--policy.encoder_path={encoder}",
                f"--policy.offline_steps={cfg.pixel_offline_steps}",
                f"--policy.transition_steps={cfg.pixel_online_steps // 2}",
            ],
            out / "pixels",
            cfg.pixel_online_steps,
            eval_episodes=10,  # ten envs rendering three views each
        )

    rows = [json.loads(line) for line in (state_run / "eval.jsonl").read_text().splitlines()]
    print(f"\nquickstart done in {time.perf_counter() - start:.0f} s")
    print(f"  state policy, success by online env step: {_curve(rows)}")
    print(f"  lerobot-eval ({cfg.eval_episodes} episodes): {success:.0f}% success")
    print(f"  policy (LeRobot format): {state_run / 'policy'}")
    print(f"  eval log and curve:      {state_run / 'eval.csv'}, {state_run / 'learning_curve.png'}")
    print(f"  lerobot-eval videos:     {out / 'state_lerobot_eval' / 'videos'}")
    if pixel_run is not None:
        pixel_rows = [json.loads(line) for line in (pixel_run / "eval.jsonl").read_text().splitlines()]
        print(f"  pixel demo (not a result), success by online env step: {_curve(pixel_rows)}")
        print(f"  pixel demo: encoder {encoder}, policy {pixel_run / 'policy'}")
    if success < cfg.min_success:
        raise QuickstartFailed(
            f"the state policy scored {success:.0f}% in lerobot-eval, below {cfg.min_success:.0f}%: "
            f"see {state_run / 'eval.csv'}"
        )


class QuickstartFailed(O2OError):
    """The main job ran, but its policy does not work."""


def _curve(rows: list[dict]) -> str:
    return ", ".join(f"{r['env_step']}: {r['success']:.0%}" for r in rows)


def _train(cfg: QuickstartConfig, args: list[str], out: Path, online_steps: int, eval_episodes: int) -> Path:
    import draccus

    import lerobot_policy_o2o  # noqa: F401  (the LeRobot configs)
    from lerobot_o2o.rl.trainer import TrainConfig, train

    tcfg = draccus.parse(
        TrainConfig,
        args=[
            *args,
            f"--online_steps={online_steps}",
            f"--eval.episodes={eval_episodes}",
            f"--checkpoint_every={online_steps}",
            f"--seed={cfg.seed}",
            f"--output_dir={out}",
        ],
    )
    return train(tcfg)


def _pretrain(cfg: QuickstartConfig, out: Path) -> Path:
    from lerobot_o2o.scripts import pretrain as pretrain_cli

    pcfg = pretrain_cli.PretrainConfig(
        dataset=pretrain_cli.DatasetInputConfig(
            repo_id=f"lerobot_o2o/{cfg.task}_expert", root=str(ROOT / "datasets" / f"{cfg.task}_expert")
        ),
        output_dir=str(out),
    )
    pcfg.curl.updates, pcfg.curl.seed = cfg.pixel_pretrain_updates, cfg.seed
    return pretrain_cli.run(pcfg)


def main(args: list[str] | None = None) -> None:
    run_cli("lerobot-o2o-quickstart", QuickstartConfig, run, args)


if __name__ == "__main__":
    main()
