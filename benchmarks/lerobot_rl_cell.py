"""One head-to-head cell in LeRobot's actor–learner: an algorithm on a Fetch task with a seed, the learner
(``python -m lerobot.rl.learner``) and this package's actor (``python -m lerobot_o2o.lerobot_rl.actor``) over
localhost gRPC, then the actor's evaluations copied into benchmarks/results/.

    python benchmarks/lerobot_rl_cell.py --task pick_and_place --algorithm o2o_td3 --seed 0 --online_steps 42000
    python benchmarks/lerobot_rl_cell.py --task pick_and_place --algorithm sac --seed 0 --online_steps 42000

``o2o_td3`` runs ``configs/lerobot_rl/<task>.json`` (the shipped state recipe), ``sac`` LeRobot's own SAC,
``configs/lerobot_rl/sac/<task>.json``, from the same demos. The run lives in
``outputs/lerobot_rl_bench/<task>/<algorithm>/seed<k>/`` (the actor's beside it, ``..._actor``); when the
actor has taken its ``--online_steps`` env steps and the learner has written its next checkpoint, the
learner is stopped and ``eval.jsonl`` / ``eval.csv`` (20 episodes every 1000 env steps from reset seed
100000), the resolved config and ``summary.json`` (updates, env steps/s, updates/s, provenance) go to
``benchmarks/results/lerobot_rl/<task>/<algorithm>/seed<k>/``. A killed cell starts again from nothing when
run again: LeRobot's learner resumes from its last checkpoint, not exactly, and SAC's weights do not say
how many env steps the learner holds, so a cell's numbers come from one uninterrupted run. Further
``--key=value`` flags go to both processes (e.g. ``--policy.device=cuda``).
"""

import argparse
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = {"o2o_td3": "configs/lerobot_rl/{task}.json", "sac": "configs/lerobot_rl/sac/{task}.json"}
LEARNER = [sys.executable, "-m", "lerobot.rl.learner", "--policy.discover_packages_path=lerobot_policy_o2o"]
ACTOR = [sys.executable, "-m", "lerobot_o2o.lerobot_rl.actor"]
CHECKPOINT = re.compile(r"Checkpoint policy after step (\d+)")
UPDATES_PER_S = re.compile(r"Optimization frequency loop \[Hz\]: ([0-9.]+)")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def config_path(task: str, algorithm: str) -> Path:
    path = ROOT / CONFIGS[algorithm].format(task=task)
    if not path.is_file():
        have = sorted(p.stem for p in path.parent.glob("*.json"))
        sys.exit(f"lerobot_rl_cell.py: error: no {algorithm} config for {task} ({path}): there are {have}")
    return path


def wait_for_checkpoint(log: Path, after: int, learner: subprocess.Popen, timeout: float) -> int:
    """The step of the first checkpoint the learner finishes writing past character ``after`` of its log."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        text = log.read_text(errors="replace")[after:]
        match = CHECKPOINT.search(text)
        if match and "Resume training" in text[match.end() :]:  # (logged once the checkpoint is written)
            return int(match.group(1))
        if learner.poll() is not None:
            sys.exit(f"lerobot_rl_cell.py: error: the learner stopped (exit {learner.returncode}); see {log}")
        time.sleep(2)
    sys.exit(f"lerobot_rl_cell.py: error: no learner checkpoint within {timeout:.0f} s; see {log}")


def main() -> None:
    os.chdir(ROOT)  # the configs' dataset roots are relative to the repo
    sys.path.insert(0, str(ROOT))
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--task", required=True, choices=["reach", "push", "pick_and_place"])
    parser.add_argument("--algorithm", required=True, choices=sorted(CONFIGS))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--online_steps", type=int, required=True, help="the actor's env steps")
    args, extra = parser.parse_known_args()

    from lerobot_o2o.utils.io import write_json
    from lerobot_o2o.utils.provenance import provenance
    from lerobot_o2o.utils.run_lock import RunLockedError, run_lock

    config = config_path(args.task, args.algorithm)
    run = ROOT / "outputs" / "lerobot_rl_bench" / args.task / args.algorithm / f"seed{args.seed}"
    actor_dir = Path(f"{run}_actor")
    results = ROOT / "benchmarks" / "results" / "lerobot_rl" / args.task / args.algorithm / f"seed{args.seed}"
    run.parent.mkdir(parents=True, exist_ok=True)
    flags = [
        f"--config_path={config}",
        f"--output_dir={run}",
        f"--seed={args.seed}",
        f"--job_name={args.algorithm}_{args.task}",
        f"--policy.online_steps={args.online_steps}",
        f"--policy.online_buffer_capacity={args.online_steps}",
        f"--policy.actor_learner_config.learner_port={free_port()}",
        *extra,
    ]
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "OMP_NUM_THREADS": "1"}
    learner_log, actor_log = (
        run.parent / f"seed{args.seed}.learner.log",
        run.parent / f"seed{args.seed}.actor.log",
    )
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))  # (unwinds: both stop)
    try:
        with run_lock(run.parent / f"seed{args.seed}.cell"):
            if run.exists() or actor_dir.exists():
                print(f"a killed cell is in {run}: starting again")
            shutil.rmtree(run, ignore_errors=True)
            shutil.rmtree(actor_dir, ignore_errors=True)
            learner_log.unlink(missing_ok=True)
            actor_log.unlink(missing_ok=True)
            learner = subprocess.Popen(
                [*LEARNER, *flags],
                env=env,
                stdout=learner_log.open("a"),
                stderr=subprocess.STDOUT,
            )
            started = time.time()
            try:
                with actor_log.open("a") as out:
                    actor = subprocess.run([*ACTOR, *flags], env=env, stdout=out, stderr=subprocess.STDOUT)
                if actor.returncode:
                    sys.exit(
                        f"lerobot_rl_cell.py: error: the actor failed (exit {actor.returncode}); see {actor_log}"
                    )
                acted = time.time() - started
                # the learner's next checkpoint holds every transition the actor sent
                step = wait_for_checkpoint(
                    learner_log, len(learner_log.read_text(errors="replace")), learner, 1800
                )
            finally:
                learner.send_signal(signal.SIGINT)
                learner.wait(timeout=120)
    except RunLockedError as error:
        sys.exit(f"lerobot_rl_cell.py: error: {error}")

    rates = [float(r) for r in UPDATES_PER_S.findall(learner_log.read_text(errors="replace"))]
    tmp = results.with_name(results.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for name in ("eval.jsonl", "eval.csv"):
        shutil.copy2(actor_dir / name, tmp / name)
    shutil.copy2(
        run / "checkpoints" / "last" / "pretrained_model" / "train_config.json", tmp / "train_config.json"
    )
    rows = [json.loads(line) for line in (tmp / "eval.jsonl").read_text().splitlines()]
    write_json(
        tmp / "summary.json",
        {
            "what": f"{args.algorithm} on {args.task} from state in LeRobot's actor-learner ({config.relative_to(ROOT)})",
            "seed": args.seed,
            "online_env_steps": args.online_steps,
            "learner_updates_at_last_checkpoint": step,
            "wall_s_acting": round(acted, 1),  # from the learner's start to the actor's last env step
            "actor_env_steps_per_s": round(args.online_steps / acted, 2),
            "learner_updates_per_s_median": sorted(rates)[len(rates) // 2] if rates else None,
            "first_90": next((r["env_step"] for r in rows if r["success"] >= 0.9), None),
            "machine": f"{os.cpu_count()} cores",
            "command": " ".join(sys.argv),
            **provenance(),
        },
    )
    shutil.rmtree(results, ignore_errors=True)
    tmp.rename(results)
    print(f"results: {results}")


if __name__ == "__main__":
    main()
