"""The one evaluation routine: deterministic actions on fixed seeds, success at the final step."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_o2o.envs.fetch import MAX_EPISODE_STEPS


def make_policy_env(task: str, policy_config, image_size: int | None = None, environment_state: bool = False):
    """The task env a policy acts in (its cameras, or state observations), with Fetch's 50-step time limit:
    built directly, the env never truncates by itself (gym.make adds the limit for registered ids), and
    episodes must end like the demos' do. ``environment_state`` adds the true block/goal xyz beside the
    pixels (for a critic that reads them; the actor never does)."""
    from gymnasium.wrappers import TimeLimit

    from lerobot_o2o.envs import O2OFetchEnv

    if policy_config.uses_pixels:
        cameras = [k.removeprefix("observation.images.") for k in policy_config.camera_keys]
        obs_type = "pixels_agent_pos_env_state" if environment_state else "pixels_agent_pos"
        env = O2OFetchEnv(task, cameras=cameras, image_size=image_size, obs_type=obs_type)
    else:
        env = O2OFetchEnv(task, obs_type="state")
    return TimeLimit(env, MAX_EPISODE_STEPS)


@dataclass
class EvalResult:
    success: float  # fraction of episodes with is_success at the final step (how episodes are labelled)
    success_any: float  # ... at any step (LeRobot's eval counts this one)
    mean_return: float
    episodes: int


def evaluate(env, act, episodes: int, seed: int, frames: list | None = None) -> EvalResult:
    """Roll out ``episodes`` episodes with reset seeds ``seed, seed + 1, ...``; ``act(obs) -> action``.

    ``frames``, if given, collects the global view of the first episode (for an eval video).
    """
    final, anytime, returns = [], [], []
    for i in range(episodes):
        obs, info = env.reset(seed=seed + i)
        hit, ret = bool(info["is_success"]), 0.0
        for _ in range(MAX_EPISODE_STEPS):
            obs, reward, terminated, truncated, info = env.step(act(obs))
            hit |= bool(info["is_success"])
            ret += reward
            if frames is not None and i == 0:
                frames.append(env.render())
            if terminated or truncated:
                break
        final.append(bool(info["is_success"]))
        anytime.append(hit)
        returns.append(ret)
    return EvalResult(float(np.mean(final)), float(np.mean(anytime)), float(np.mean(returns)), episodes)
