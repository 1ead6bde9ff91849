"""Collection ceiling: env steps/s with the three cameras (1 and 2 workers) and ms per rendered view.

    python benchmarks/env_throughput.py [--steps 600] [--out benchmarks/results/env_throughput.json]
    python benchmarks/env_throughput.py --part renderers [--envs 20]  # making an evaluation's pixel envs

Random actions, episodes reset on truncation (resets included in the timing). Later throughput goals
(online RL env steps/s) are expressed against the numbers this prints.
"""

from __future__ import annotations

import argparse
import functools
import os
import platform
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np

import lerobot_o2o
from lerobot_o2o.envs import CAMERA_NAMES, O2OFetchEnv, gym_id
from lerobot_o2o.utils.io import write_json


def steps_per_second_single(task: str, steps: int, **kwargs) -> float:
    env = gym.make(gym_id(task), **kwargs)
    env.reset(seed=0)
    env.step(env.action_space.sample())  # GL context made outside the timing
    start = time.perf_counter()
    for _ in range(steps):
        *_, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def _make_env(task: str, kwargs: dict, llvmpipe_threads: int | None = None) -> gym.Env:
    if llvmpipe_threads is not None:
        # Mesa's llvmpipe rasterises with one thread per core by default; read when the GL context is made.
        os.environ["LP_NUM_THREADS"] = str(llvmpipe_threads)
    return gym.make(gym_id(task), **kwargs)  # the worker imported this module, hence lerobot_o2o


def steps_per_second_vector(
    task: str, steps: int, workers: int, llvmpipe_threads: int | None = None, **kwargs
) -> float:
    vec = gym.vector.AsyncVectorEnv(
        [functools.partial(_make_env, task, kwargs, llvmpipe_threads) for _ in range(workers)],
        context="forkserver",
        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
    )
    vec.reset(seed=list(range(workers)))
    actions = np.zeros((workers, 4), dtype=np.float32)
    vec.step(actions)
    start = time.perf_counter()
    for _ in range(steps // workers):
        vec.step(np.random.uniform(-1, 1, (workers, 4)).astype(np.float32))
    rate = (steps // workers) * workers / (time.perf_counter() - start)
    vec.close()
    return rate


def ms_per_view(task: str, image_size: int, multisampling: bool, repeats: int = 200) -> dict[str, float]:
    env = O2OFetchEnv(task, image_size=image_size, multisampling=multisampling)
    env.reset(seed=0)
    out = {}
    for camera in CAMERA_NAMES:
        env.render_camera(camera)
        start = time.perf_counter()
        for _ in range(repeats):
            env.render_camera(camera)
        out[camera] = 1000 * (time.perf_counter() - start) / repeats
    env.close()
    return out


def renderers(task: str, envs: int) -> dict[str, float]:
    """Seconds to make ``envs`` pixel envs and render each one's first view (an evaluation keeps one env per
    episode), their renderers sharing this process's GL context as the env makes them, against a
    ``mujoco.Renderer`` (a GL context of its own) for each of the same models."""
    import mujoco

    made = [O2OFetchEnv(task, image_size=64) for _ in range(envs)]
    start = time.perf_counter()
    for seed, env in enumerate(made):
        env.reset(seed=seed)  # (renders the observed views: the env's renderer is made here)
    shared = time.perf_counter() - start
    start = time.perf_counter()
    for env in made:
        with mujoco.Renderer(env.sim.model, 64, 64) as own:
            own.update_scene(env.sim.data, camera=0)
            own.render()
    own_contexts = time.perf_counter() - start
    for env in made:
        env.close()
    return {"task": task, "envs": envs, "shared_context_s": shared, "own_contexts_s": own_contexts}


def _machine() -> str:
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=["steps", "renderers"], default="steps")
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--envs", type=int, default=20, help="--part renderers: envs made in one process")
    parser.add_argument("--tasks", nargs="+", default=["reach", "pick_and_place"])
    parser.add_argument(
        "--out",
        default=None,
        help="default benchmarks/results/env_throughput.json (--part renderers: renderers.json)",
    )
    args = parser.parse_args()
    if args.part == "renderers":
        O2OFetchEnv("reach", image_size=64).reset(seed=0)  # imports and the process's GL context, untimed
        rows = [renderers(task, args.envs) for task in args.tasks]
        for r in rows:
            print(
                f"{r['task']}: {r['envs']} pixel envs made and first rendered in {r['shared_context_s']:.1f} s "
                f"(renderers in one GL context); {r['own_contexts_s']:.1f} s with a GL context each"
            )
        out = Path(args.out or "benchmarks/results/renderers.json")
        write_json(out, {"machine": _machine(), "mujoco_gl": os.environ["MUJOCO_GL"], "rows": rows})
        return
    args.out = args.out or "benchmarks/results/env_throughput.json"

    rows = []
    for task in args.tasks:
        for image_size, msaa in ((100, False), (84, False), (100, True)):
            kwargs = {"image_size": image_size, "multisampling": msaa}
            row = {"task": task, "image_size": image_size, "multisampling": msaa}
            row["views_ms"] = ms_per_view(task, image_size, msaa)
            row["steps_per_s_1_worker"] = steps_per_second_single(task, args.steps, **kwargs)
            row["steps_per_s_2_workers"] = steps_per_second_vector(task, args.steps, 2, **kwargs)
            row["steps_per_s_2_workers_lp1"] = steps_per_second_vector(task, args.steps, 2, 1, **kwargs)
            rows.append(row)
            print(row, flush=True)
        physics = steps_per_second_single(task, args.steps * 4, obs_type="state")
        rows.append({"task": task, "obs_type": "state", "steps_per_s_1_worker": physics})

    result = {
        "machine": _machine(),
        "mujoco_gl": os.environ["MUJOCO_GL"],
        "lerobot_o2o": lerobot_o2o.__version__,
        "steps": args.steps,
        "rows": rows,
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    write_json(Path(args.out), result)

    print(
        "\n| task | obs | size | MSAA | ms/view (global, wrist, goal) | steps/s 1 worker | steps/s 2 workers "
        "| 2 workers, LP_NUM_THREADS=1 |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        if r.get("obs_type") == "state":
            print(
                f"| {r['task']} | state (no render) | - | - | - | {r['steps_per_s_1_worker']:.0f} | - | - |"
            )
            continue
        views = ", ".join(f"{r['views_ms'][c]:.1f}" for c in CAMERA_NAMES)
        print(
            f"| {r['task']} | 3 cameras | {r['image_size']} | {'on' if r['multisampling'] else 'off'} | {views} "
            f"| {r['steps_per_s_1_worker']:.0f} | {r['steps_per_s_2_workers']:.0f} "
            f"| {r['steps_per_s_2_workers_lp1']:.0f} |"
        )
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
