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

On 2+ cores step 1 (with its ``lerobot-eval``) runs in a spawned process beside steps 2-3, its output in
``output_dir/state.log``.

Everything goes to ``output_dir``; an existing one is replaced only with ``--overwrite=true``.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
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
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    runs = {"state": out / "state"}
    print(
        f"[1/{3 if cfg.pixels else 1}] O2O-TD3 from true state on {cfg.task} ({cfg.state_config})", flush=True
    )
    # The state part (one core: its updates) runs beside the pixel part (demos, then a run whose env and
    # evaluations have processes of their own), each with one torch thread: on 2 cores this hides the state
    # part's minutes. One core: one after the other.
    if cfg.pixels and (os.cpu_count() or 1) >= 2:
        log = out / "state.log"
        print(f"      in a process of its own, beside steps 2-3 (its output: {log})", flush=True)
        with Background(_state_part, (cfg, 1), log) as state:
            runs["pixels"] = _pixel_part(cfg)
            if state.running():
                print("      waiting for step 1", flush=True)
            state.wait()
    else:
        _state_part(cfg)
        if cfg.pixels:
            runs["pixels"] = _pixel_part(cfg)
    scores = {name: _score(_eval_dir(cfg, name)) for name in runs}

    print(f"\nquickstart done in {time.perf_counter() - start:.0f} s")
    for name, run_dir in runs.items():
        rows = [json.loads(line) for line in (run_dir / "eval.jsonl").read_text().splitlines()]
        print(f"  {name} policy, success by online env step: {_curve(rows)}")
        print(f"    lerobot-eval ({cfg.eval_episodes} episodes): {scores[name]:.0f}% success")
        print(f"    policy (LeRobot format): {run_dir / 'policy'}")
        print(f"    eval log and curve: {run_dir / 'eval.csv'}, {run_dir / 'learning_curve.png'}")
        print(f"    lerobot-eval videos: {_eval_dir(cfg, name) / 'videos'}")
    failed = {name: score for name, score in scores.items() if score < cfg.min_success}
    if failed:
        raise QuickstartFailed(
            ", ".join(
                f"the {name} policy scored {score:.0f}% in lerobot-eval, below {cfg.min_success:.0f}%: "
                f"see {runs[name] / 'eval.csv'}"
                for name, score in failed.items()
            )
        )


def _state_part(cfg: QuickstartConfig, torch_threads: int = 0) -> None:
    """Step 1: the shipped state recipe with the cut online budget, then ``lerobot-eval`` on its policy."""
    args = [f"--config_path={ROOT / cfg.state_config}", f"--torch_threads={torch_threads}"]
    run_dir = _train(cfg, args, Path(cfg.output_dir) / "state", cfg.online_steps)
    print(f"      lerobot-eval on the state policy ({cfg.eval_episodes} episodes)", flush=True)
    _lerobot_eval(cfg, "state", run_dir)


def _pixel_part(cfg: QuickstartConfig) -> Path:
    """Steps 2-3: the pixel recipe's demos, the recipe with the cut online budget, ``lerobot-eval``."""
    out = Path(cfg.output_dir)
    demos = _record_demos(cfg, out / "datasets")
    print(f"[3/3] O2O-TD3 from the cameras ({cfg.pixel_config}, {cfg.pixel_encoder})", flush=True)
    args = [
        f"--config_path={ROOT / cfg.pixel_config}",
        f"--policy.encoder_path={ROOT / cfg.pixel_encoder}",
        f"--dataset.root={demos}",
    ]
    run_dir = _train(cfg, args, out / "pixels", cfg.pixel_online_steps)
    print(f"      lerobot-eval on the pixel policy ({cfg.eval_episodes} episodes)", flush=True)
    _lerobot_eval(cfg, "pixels", run_dir)
    return run_dir


def _lerobot_eval(cfg: QuickstartConfig, name: str, run_dir: Path) -> None:
    from lerobot_o2o.envs.configs import lerobot_env_args
    from lerobot_o2o.rl.evaluate import run_lerobot_eval

    policy = json.loads((run_dir / "policy" / "config.json").read_text())
    out = _eval_dir(cfg, name)
    run_lerobot_eval(run_dir / "policy", cfg.task, out, cfg.eval_episodes, cfg.seed, lerobot_env_args(policy))


def _eval_dir(cfg: QuickstartConfig, name: str) -> Path:
    """Where ``lerobot-eval`` writes its output for the ``name`` ("state", "pixels") policy."""
    return Path(cfg.output_dir) / f"{name}_lerobot_eval"


def _score(eval_dir: Path) -> float:
    """``pc_success`` of the ``eval_info.json`` that ``lerobot-eval`` wrote."""
    return float(json.loads((eval_dir / "eval_info.json").read_text())["overall"]["pc_success"])


class Background:
    """``target(*args)`` in a spawned process whose stdout and stderr go to ``log``; ``wait()`` raises
    :class:`BackgroundFailed` (naming the log, which holds the traceback) if it did not end cleanly, or for
    bad input (an :class:`O2OError` there) that error's one line as an ``O2OError`` here. Used as a
    context manager: leaving the block early (an error, Ctrl-C) stops the process, so none outlives the job."""

    def __init__(self, target, args: tuple, log: Path):
        import multiprocessing

        self.log = Path(log)
        self._process = multiprocessing.get_context("spawn").Process(
            target=_logged, args=(target, args, str(self.log)), daemon=True
        )

    def __enter__(self) -> Background:
        self._process.start()
        return self

    def __exit__(self, *exc) -> None:
        if self._process.is_alive():
            self._process.terminate()
        self._process.join()

    def running(self) -> bool:
        return self._process.is_alive()

    def wait(self) -> None:
        self._process.join()
        if self._process.exitcode == BAD_INPUT:  # one line, as the command gives bad input in this process
            raise O2OError(self.log.read_text(errors="replace").strip().splitlines()[-1])
        if self._process.exitcode != 0:
            tail = self.log.read_text(errors="replace").splitlines()[-15:] if self.log.exists() else []
            print("\n".join(tail), file=sys.stderr)
            raise BackgroundFailed(
                f"the process beside the main one ended with exit code {self._process.exitcode}: "
                f"its output and traceback are in {self.log} (last lines above)"
            )


BAD_INPUT = 2  # a background part's exit status for an O2OError (any other failure is a bug)


class BackgroundFailed(RuntimeError):
    """A background part of the job crashed: a bug, reported with where its traceback is."""


def _logged(target, args: tuple, log: str) -> None:
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(fd, 1)  # the C level too (MuJoCo, torch), not only Python's streams
    os.dup2(fd, 2)
    os.close(fd)
    # open for the process's life: multiprocessing prints a crash's traceback to stderr after the target
    sys.stdout = open(1, "w", buffering=1, closefd=False)  # noqa: SIM115
    sys.stderr = open(2, "w", buffering=1, closefd=False)  # noqa: SIM115
    try:
        target(*args)
    except O2OError as e:  # bad input: its one line, last in the log, for the main process to show
        print(e, file=sys.stderr, flush=True)
        sys.exit(BAD_INPUT)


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
    print(f"[2/3] {rcfg.num_episodes} expert demos at {rcfg.image_size} px for the pixel recipe", flush=True)
    record_cli.run(rcfg)
    return Path(rcfg.dataset.root)


def main(args: list[str] | None = None) -> None:
    run_cli("lerobot-o2o-quickstart", QuickstartConfig, run, args)


if __name__ == "__main__":
    main()
