"""The actor for this package's Fetch tasks on LeRobot's transport (state or pixels, headless):

    python -m lerobot.rl.learner --policy.discover_packages_path=lerobot_policy_o2o \\
        --config_path=configs/lerobot_rl/reach.json
    python -m lerobot_o2o.lerobot_rl.actor --config_path=configs/lerobot_rl/reach.json

LeRobot's own actor (``python -m lerobot.rl.actor``) builds gym_manipulator's envs (gym_hil's sims, a robot
and its teleoperator); this one builds the ``o2o_fetch`` env the policy reads and acts as
``lerobot-o2o-train``'s collector does: the behaviour policy at schedule time ``t = offline_steps + env step``
(``explore_batch``: g(t)'s exploration, IBRL's choice between the actors). It takes its first step once the
learner's weights have ended the offline phase, streams its transitions every 10 steps, loads the latest
weights between episodes and, with ``policy.max_steps_ahead``, waits while it is that many env steps ahead of
the learner's online updates (updates per env step then stay ~1, as in ``lerobot-o2o-train``). It also
evaluates the weights it holds every ``policy.eval_every`` env steps, as ``lerobot-o2o-train`` does
(``eval.jsonl`` in its run directory). The gRPC clients are LeRobot's (``lerobot.rl.actor``).

Another LeRobot policy (0.6.1's SAC, ``configs/lerobot_rl/sac/``) acts as LeRobot's actor makes it act
(:class:`Acting`), from the learner's first weights, under the same pacing and evaluation.
"""

import logging
import os
import sys
import time
from queue import Queue
from threading import Thread

import numpy as np
import torch

import lerobot_policy_o2o  # noqa: F401  (o2o_fetch, o2o_td3_rl and, once lerobot.rl is loaded, o2o_td3)


def main() -> None:
    from lerobot.configs import parser
    from lerobot.utils.import_utils import require_package

    require_package("grpcio", extra="hilserl", import_name="grpc")
    import lerobot.rl.algorithms  # noqa: F401  (before the plugin registers o2o_td3)
    from lerobot.rl.train_rl import TrainRLServerPipelineConfig

    from lerobot_o2o.lerobot_rl.algorithm import install

    install()

    @parser.wrap()  # LeRobot's --config_path / --key=value parsing
    def actor_cli(cfg: TrainRLServerPipelineConfig) -> None:
        run(cfg)

    actor_cli()


def run(cfg) -> None:
    from pathlib import Path

    from lerobot.rl.actor import (
        establish_learner_connection,
        learner_service_client,
        receive_policy,
        send_interactions,
        send_transitions,
    )
    from lerobot.utils.process import ProcessSignalHandler
    from lerobot.utils.utils import init_logging

    from lerobot_o2o.errors import ConfigError

    # its own run directory beside the learner's (LeRobot refuses an existing one; one writer per directory)
    cfg.output_dir = Path(f"{cfg.output_dir}_actor")
    cfg.validate()
    if cfg.policy.concurrency.actor != "threads":
        raise ConfigError("this actor runs its transport in threads: set --policy.concurrency.actor=threads")
    os.makedirs(os.path.join(cfg.output_dir, "logs"), exist_ok=True)
    init_logging(log_file=os.path.join(cfg.output_dir, "logs", f"actor_{cfg.job_name}.log"))
    shutdown_event = ProcessSignalHandler(use_threads=True).shutdown_event
    al = cfg.policy.actor_learner_config
    client, channel = learner_service_client(host=al.learner_host, port=al.learner_port)
    if not establish_learner_connection(client, shutdown_event):
        sys.exit(
            f"actor: error: no learner answers at {al.learner_host}:{al.learner_port}: start "
            "python -m lerobot.rl.learner with the same config first"
        )
    queues = {"parameters": Queue(), "transitions": Queue(), "interactions": Queue()}
    threads = [
        Thread(target=fn, args=(cfg, queues[name], shutdown_event, client, channel), daemon=True)
        for fn, name in (
            (receive_policy, "parameters"),
            (send_transitions, "transitions"),
            (send_interactions, "interactions"),
        )
    ]
    for thread in threads:
        thread.start()
    try:
        act(cfg, shutdown_event, **queues)
    finally:
        shutdown_event.set()
        for thread in threads:
            thread.join(timeout=10)
        channel.close()


def act(cfg, shutdown_event, parameters: Queue, transitions: Queue, interactions: Queue) -> None:
    """The collection loop: wait for the end-of-offline weights, then ``online_steps`` env steps."""
    from lerobot.envs.utils import preprocess_observation
    from lerobot.policies import make_policy, make_pre_post_processors
    from lerobot.rl.actor import push_transitions_to_transport_queue
    from lerobot.rl.algorithms.factory import make_algorithm
    from lerobot.rl.queue import get_last_item_from_queue
    from lerobot.transport.utils import bytes_to_state_dict, python_object_to_bytes
    from lerobot.utils.random_utils import set_seed

    from lerobot_o2o.lerobot_rl.algorithm import UPDATES
    from lerobot_o2o.rl.evaluate import stack_observations

    set_seed(cfg.seed)
    policy = make_policy(cfg=cfg.policy, env_cfg=cfg.env).eval()
    algorithm = make_algorithm(cfg=cfg.algorithm, policy=policy)
    processors = make_pre_post_processors(policy_cfg=cfg.policy, dataset_stats=cfg.policy.dataset_stats)
    acting = Acting(policy, *processors)
    env = acting.make_env(cfg.env)
    keys = list(cfg.policy.input_features)
    offline_steps = getattr(policy.config, "offline_steps", 0)  # (an algorithm without an offline phase: 0)
    rng = np.random.default_rng(cfg.seed)
    evaluation = Evaluation(cfg, acting)
    learner = {"updates": 0}  # the update count of the weights loaded last

    def observe(obs) -> dict[str, torch.Tensor]:
        batch = acting.transition_observation(preprocess_observation(stack_observations([obs])))
        return {k: batch[k] for k in keys}

    def load_latest(block: bool) -> int | None:
        """The newest weights the learner pushed, if any: loaded; returns the learner's env-step count (0
        where its weights do not say)."""
        item = get_last_item_from_queue(parameters, block=block, timeout=1.0)
        if item is None:
            return None
        weights = bytes_to_state_dict(item)
        if UPDATES not in weights:  # (a learner started without the plugin: its shims are not installed)
            sys.exit(
                "actor: error: the learner's weights carry no update count: start it with "
                "--policy.discover_packages_path=lerobot_policy_o2o"
            )
        algorithm.load_weights(weights, device=cfg.policy.device)
        learner["updates"] = int(weights[UPDATES])
        logging.info("[ACTOR] weights of update %d loaded", learner["updates"])
        return int(weights.get("env_steps", 0))

    logging.info("[ACTOR] waiting for the learner's end-of-offline weights (%d updates)", offline_steps)
    start = None
    while learner["updates"] < offline_steps or start is None:
        if shutdown_event.is_set():
            return
        start = load_latest(block=True)
    logging.info("[ACTOR] acting from update %d (env step %d)", learner["updates"], start)
    first, step = start, start
    evaluation.at(step, learner["updates"])  # the end-of-offline policy (resumed: where the learner stands)
    obs, _ = env.reset(seed=cfg.seed + 10_000_000 + step)
    batch, episode, episode_return = observe(obs), [], 0.0
    started = time.perf_counter()
    ahead = getattr(cfg.policy, "max_steps_ahead", DEFAULT_STEPS_AHEAD)
    while step < cfg.policy.online_steps and not shutdown_event.is_set():
        while ahead is not None and steps_ahead(step, learner["updates"], offline_steps) > ahead:
            if shutdown_event.is_set():
                return
            load_latest(block=True)  # the learner catches up (its next push)
        action = acting.explore(batch, offline_steps + step + 1, rng)
        obs, reward, terminated, truncated, info = env.step(action[0])
        next_batch = observe(obs)
        episode.append(
            {
                "state": {k: v.cpu() for k, v in batch.items()},
                "action": torch.as_tensor(action),
                "reward": float(reward),
                "next_state": {k: v.cpu() for k, v in next_batch.items()},
                "done": bool(terminated),
                "truncated": bool(truncated),
                "complementary_info": {},
            }
        )
        batch, episode_return, step = next_batch, episode_return + float(reward), step + 1
        if len(episode) == 10 or terminated or truncated:  # (soon after the hand-over: the learner waits)
            push_transitions_to_transport_queue(episode, transitions)
            episode = []
        if terminated or truncated:
            rate = (step - first) / max(time.perf_counter() - started, 1e-9)
            message = {
                "Episodic reward": episode_return,
                "Interaction step": step,
                "is_success": float(info.get("is_success", 0.0)),
                "env_steps_per_s": rate,
            }
            interactions.put(python_object_to_bytes(message))
            logging.info(
                "[ACTOR] step %d: episode return %.1f, success %d",
                step,
                episode_return,
                message["is_success"],
            )
            load_latest(block=False)
            evaluation.at(step, learner["updates"])
            obs, _ = env.reset(seed=cfg.seed + 10_000_000 + step)
            batch, episode_return = observe(obs), 0.0
    evaluation.at(step, learner["updates"], final=True)
    evaluation.close()
    env.close()


DEFAULT_STEPS_AHEAD = 500  # a policy config without max_steps_ahead (LeRobot's): o2o_td3_rl's default


class Acting:
    """How the actor acts with the learner's policy. This package's policies act as ``lerobot-o2o-train``'s
    collector does (``explore_batch``: the schedule's exploration, IBRL's choice between the actors) and
    normalise their own inputs; any other LeRobot policy (0.6.1's SAC: ``gaussian_actor``) acts as LeRobot's
    actor makes it: its preprocessor's observation, ``select_action`` (SAC samples its Gaussian), its
    postprocessor's action, the transitions holding the raw observations that the learner normalises."""

    def __init__(self, policy, preprocessor, postprocessor):
        self.policy, self.preprocessor, self.postprocessor = policy, preprocessor, postprocessor
        self.ours = hasattr(policy, "explore_batch")

    def make_env(self, env_cfg):
        """The env the policy reads: for this package's policies the one ``lerobot-o2o-train`` evaluates
        them in; for others the ``o2o_fetch`` env as ``--env.*`` says (its gym id and kwargs, as LeRobot's
        ``make_env`` builds it: with its episode length)."""
        import gymnasium as gym

        from lerobot_o2o.rl.evaluate import make_policy_env

        if self.ours:
            return make_policy_env(
                env_cfg.task, self.policy.config, image_size=env_cfg.image_size, camera_rig=env_cfg.camera_rig
            )
        return gym.make(env_cfg.gym_id, **env_cfg.gym_kwargs)

    def transition_observation(self, observation: dict) -> dict:
        """An observation as the transitions carry it to the learner."""
        return self.preprocessor(observation) if self.ours else observation

    def explore(self, batch: dict, t: int, rng) -> np.ndarray:
        """The behaviour policy's actions (schedule time ``t``, for this package's policies)."""
        if self.ours:
            return self.policy.explore_batch(batch, t, rng)
        return self.act(self.preprocessor.process_observation(batch))

    # the evaluation's featurizer (rl/evaluations.Evaluations): its batch, then its actions
    def lerobot_batch(self, obs: dict) -> dict:
        from lerobot.envs.utils import preprocess_observation

        batch = preprocess_observation(obs)
        return self.preprocessor(batch) if self.ours else self.preprocessor.process_observation(batch)

    @torch.no_grad()
    def act(self, batch: dict) -> np.ndarray:
        action = self.policy.select_action(batch)  # (this package's: deterministic, in the env's units)
        return (action if self.ours else self.postprocessor.process_action(action)).cpu().numpy()


class Evaluation:
    """When the actor evaluates: at its first step and every ``policy.eval_every`` env steps, with
    lerobot-o2o-train's own :class:`~lerobot_o2o.rl.evaluations.Evaluations` (its envs side by side, its
    ``eval.jsonl`` / ``eval.csv`` rows) in the actor's run directory; a resumed actor keeps the rows its log
    has and skips their env steps. A policy config without the eval fields (LeRobot's) evaluates with
    o2o_td3_rl's defaults."""

    def __init__(self, cfg, acting: Acting):
        import json
        from pathlib import Path

        from lerobot_o2o.lerobot_rl.configuration_o2o_td3_rl import O2OTD3RLConfig
        from lerobot_o2o.rl.config import EvalConfig
        from lerobot_o2o.rl.evaluations import Evaluations

        p, defaults = cfg.policy, O2OTD3RLConfig
        every, episodes, seed = (
            getattr(p, name, getattr(defaults, name)) for name in ("eval_every", "eval_episodes", "eval_seed")
        )
        self.every, self.policy, out = every, acting.policy, Path(cfg.output_dir)
        envs = [acting.make_env(cfg.env) for _ in range(min(episodes, 20))] if every else []
        eval_cfg = EvalConfig(every=every, episodes=episodes, seed=seed)
        self.evals = Evaluations(eval_cfg, out, acting, None, envs, [])
        log = out / "eval.jsonl"
        self.evals.rows = [json.loads(line) for line in log.read_text().splitlines()] if log.exists() else []
        self.next = None  # the next env step due (set at the first call)

    def at(self, step: int, updates: int, final: bool = False) -> None:
        """Evaluate at ``step`` if one is due there (the first call, each multiple of ``every``, the end);
        ``updates``: the learner's update count of the weights acting."""
        if not self.every:
            return
        if self.next is None:
            self.next = step
        if (step < self.next and not final) or any(r["env_step"] == step for r in self.evals.rows):
            return
        row = self.evals.run({"env_step": step, "update": updates}, {}, self.policy.state_dict)
        self.next = (step // self.every + 1) * self.every
        logging.info("[ACTOR] evaluation at env step %d: success %.0f%%", step, 100 * row["success"])

    def close(self) -> None:
        self.evals.close()


def steps_ahead(env_step: int, updates: int, offline_steps: int) -> int:
    """How many env steps the actor is ahead of the learner's online updates (as its last weights say)."""
    return env_step - max(updates - offline_steps, 0)


if __name__ == "__main__":
    main()
