"""The one evaluation routine: deterministic actions on fixed seeds, success at the final step, and the
stages each episode reached on the way (``lerobot_o2o.envs.stages``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_o2o.envs.fetch import MAX_EPISODE_STEPS
from lerobot_o2o.envs.stages import StageInfo
from lerobot_o2o.rl.collector import LocalEnv


def make_policy_env(
    task: str,
    policy_config,
    image_size: int | None = None,
    environment_state: bool | None = None,
    camera_rig: str | None = None,
):
    """The task env a policy acts in (its cameras, or state observations), with Fetch's 50-step time limit:
    built directly, the env never truncates by itself (gym.make adds the limit for registered ids), and
    episodes must end like the demos' do. ``environment_state`` adds the true block/goal xyz beside the
    pixels; None: where the policy reads them (the goal columns of ``goal_vector``, a critic's privileged
    block). ``camera_rig``: None renders the rig the policy's encoder was pretrained on (the default rig when
    it does not say)."""
    from gymnasium.wrappers import TimeLimit

    from lerobot_o2o.envs import O2OFetchEnv
    from lerobot_o2o.envs.cameras import DEFAULT_RIG

    if policy_config.uses_pixels:
        if environment_state is None:
            environment_state = policy_config.reads_environment_state
        cameras = [k.removeprefix("observation.images.") for k in policy_config.camera_keys]
        obs_type = "pixels_agent_pos_env_state" if environment_state else "pixels_agent_pos"
        if camera_rig is None:
            encoder = getattr(policy_config, "encoder_config", None) or {}
            camera_rig = encoder.get("camera_rig") or DEFAULT_RIG
        env = O2OFetchEnv(
            task, cameras=cameras, image_size=image_size, obs_type=obs_type, camera_rig=camera_rig
        )
    else:
        env = O2OFetchEnv(task, obs_type="state")
    return TimeLimit(env, MAX_EPISODE_STEPS)


@dataclass
class EvalResult:
    success: float  # fraction of episodes with is_success at the final step (how episodes are labelled)
    success_any: float  # ... at any step (LeRobot's eval counts this one)
    mean_return: float
    episodes: int
    # fraction of episodes that reached each stage of the task at some step (envs/stages.py)
    stages: dict[str, float] = field(default_factory=dict)
    # one {"success", "return", <stage>: bool, ...} per episode, in reset-seed order
    per_episode: list[dict[str, Any]] = field(default_factory=list)

    def row(self) -> dict[str, Any]:
        """Flat eval-log fields: ``success`` ..., ``stage_<name>`` means, and ``per_episode``."""
        return {
            "success": self.success,
            "success_any": self.success_any,
            "mean_return": self.mean_return,
            "episodes": self.episodes,
            **{f"stage_{name}": value for name, value in self.stages.items()},
            "per_episode": self.per_episode,
        }


def evaluate(envs, act, episodes: int, seed: int, frames: list | None = None) -> EvalResult:
    """Roll out ``episodes`` episodes with reset seeds ``seed, seed + 1, ...``.

    ``envs`` is one env or a list of them: episodes run side by side in waves of ``len(envs)``, and
    ``act(obs) -> actions`` gets the wave's observations stacked (leading dimension: one per running
    episode) and returns one action per row, so the policy runs once per step for the whole wave. An env
    may also be another process's (``rl/collector.py``'s ``RemoteEvalEnv``): its steps are sent first and
    run there while this process steps its own. ``frames``, if given, collects the global view of the first
    episode (for an eval video; ``envs[0]`` must then be in this process).
    """
    envs = list(envs) if isinstance(envs, list | tuple) else [envs]
    handles = [env if getattr(env, "remote", False) else LocalEnv(StageInfo(env)) for env in envs]
    runs: list[dict[str, Any]] = []
    for first in range(0, episodes, len(handles)):
        wave = list(range(min(len(handles), episodes - first)))
        obs, returns, infos = [], [0.0] * len(wave), [{} for _ in wave]
        for j in wave:
            o, infos[j] = handles[j].reset(seed=seed + first + j)
            obs.append(o)
        running = wave
        for _ in range(MAX_EPISODE_STEPS):
            actions = dict(zip(running, act(stack_observations([obs[j] for j in running])), strict=True))
            order = sorted(running, key=lambda j: not handles[j].remote)  # the other process's first
            for j in order:
                handles[j].step_async(actions[j])
            still = []
            for j in order:
                obs[j], reward, terminated, truncated, infos[j] = handles[j].step_wait()
                returns[j] += reward
                if frames is not None and first + j == 0:
                    frames.append(handles[j].render())
                if not (terminated or truncated):
                    still.append(j)
            running = sorted(still)
            if not running:
                break
        for j in wave:
            runs.append(
                {"success": bool(infos[j]["is_success"]), "return": float(returns[j]), **infos[j]["stages"]}
            )
    stages = [k for k in runs[0] if k not in ("success", "return")]
    return EvalResult(
        success=float(np.mean([r["success"] for r in runs])),
        success_any=float(np.mean([r["at_goal"] for r in runs])),
        mean_return=float(np.mean([r["return"] for r in runs])),
        episodes=episodes,
        stages={name: float(np.mean([r[name] for r in runs])) for name in stages},
        per_episode=runs,
    )


def stack_observations(observations: list[dict[str, Any]]) -> dict[str, Any]:
    """Env observations (nested dicts of arrays) -> one dict of arrays with a leading dimension, as a
    vector env returns them."""
    first = observations[0]
    if isinstance(first, dict):
        return {k: stack_observations([o[k] for o in observations]) for k in first}
    return np.stack(observations)


def lerobot_eval_flags(
    policy_path: Path | str,
    task: str,
    output_dir: Path | str,
    episodes: int,
    seed: int = 0,
    extra_args: tuple[str, ...] = (),
) -> list[str]:
    """``lerobot-eval``'s flags for a saved policy on ``task``: CPU, one env at a time."""
    return [
        f"--policy.path={policy_path}",
        "--env.type=o2o_fetch",
        f"--env.task={task}",
        *extra_args,
        f"--eval.n_episodes={episodes}",
        "--eval.batch_size=1",
        "--policy.device=cpu",
        f"--seed={seed}",
        f"--output_dir={output_dir}",
    ]


def run_lerobot_eval(
    policy_path: Path | str,
    task: str,
    output_dir: Path | str,
    episodes: int,
    seed: int = 0,
    extra_args: tuple[str, ...] = (),
) -> dict[str, Any]:
    """LeRobot's own ``lerobot-eval`` on a saved policy, in a subprocess (CPU, one env at a time); returns
    the ``overall`` metrics of the ``eval_info.json`` it writes into ``output_dir`` (``pc_success`` counts
    success at any step of an episode). ``extra_args``: e.g. ``("--env.obs_type=state",)``."""
    import json
    import subprocess
    import sys

    cmd = [
        str(Path(sys.executable).parent / "lerobot-eval"),
        *lerobot_eval_flags(policy_path, task, output_dir, episodes, seed, extra_args),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"lerobot-eval failed ({' '.join(cmd)}):\n{proc.stderr[-3000:]}")
    return json.loads((Path(output_dir) / "eval_info.json").read_text())["overall"]
