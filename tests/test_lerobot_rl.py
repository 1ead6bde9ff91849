"""O2O-TD3 in LeRobot's actor–learner (``lerobot.rl``): the registry, the algorithm's clock and batches, the
fast dataset conversion, and a learner and an actor over localhost gRPC."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "lerobot_rl" / "reach.json"


@pytest.fixture(scope="module")
def rl():
    pytest.importorskip("grpc")
    import lerobot.rl.algorithms  # noqa: F401

    import lerobot_policy_o2o  # noqa: F401
    from lerobot_o2o.lerobot_rl import algorithm

    algorithm.install()
    return algorithm


def tiny_algorithm(rl, task: str | None = "reach", **policy):
    from lerobot.policies import make_policy

    import lerobot_policy_o2o  # noqa: F401
    from lerobot_o2o.envs.configs import O2OFetchEnvConfig
    from lerobot_o2o.lerobot_rl.configuration_o2o_td3_rl import O2OTD3RLConfig

    fields = json.loads(CONFIG.read_text())["policy"]
    fields = {k: v for k, v in fields.items() if k not in ("type", "actor_learner_config")}
    cfg = O2OTD3RLConfig(
        **(fields | {"hidden_dims": [32, 32], "offline_steps": 5, "transition_steps": 10} | policy)
    )
    p = make_policy(cfg, env_cfg=O2OFetchEnvConfig(task="reach", obs_type="state"))
    algo = rl.O2OTD3Algorithm(p, rl.O2OTD3AlgorithmConfig(policy_config=cfg, task=task))
    algo.make_optimizers_and_scheduler()
    return algo


def buffer(n: int, seed: int, capacity: int = 500):
    from lerobot.rl.buffer import ReplayBuffer

    g = torch.Generator().manual_seed(seed)
    keys = ["observation.state", "observation.environment_state"]
    buf = ReplayBuffer(capacity=capacity, device="cpu", state_keys=keys, optimize_memory=True)
    for i in range(n):
        state = {
            "observation.state": torch.randn(1, 10, generator=g),
            "observation.environment_state": torch.randn(1, 6, generator=g),
        }
        buf.add(state, torch.rand(1, 4, generator=g) * 2 - 1, -1.0, state, False, i % 50 == 49)
    return buf


class Mixer:
    def __init__(self, online, offline, online_ratio=0.75):
        self.online_buffer, self.offline_buffer, self.online_ratio = online, offline, online_ratio


def test_the_shim_registers_o2o_td3_in_lerobots_rl_registry(rl):
    """(The plugin's own path, discovery under ``python -m lerobot.rl.learner``, is the gRPC test's.)"""
    from lerobot.configs import PreTrainedConfig
    from lerobot.rl.algorithms.factory import get_algorithm_class, make_algorithm_config

    assert get_algorithm_class("o2o_td3") is rl.O2OTD3Algorithm
    assert get_algorithm_class("sac").__name__ == "SACAlgorithm"  # upstream's still answers
    assert isinstance(make_algorithm_config("o2o_td3"), rl.O2OTD3AlgorithmConfig)
    assert "o2o_td3_rl" in PreTrainedConfig.get_known_choices()


def test_the_offline_phase_runs_on_the_dataset_alone_then_the_clock_follows_env_steps(rl):
    algo = tiny_algorithm(rl)
    offline, online = buffer(100, 0), buffer(0, 1)
    it = algo.configure_data_iterator(Mixer(online, offline), batch_size=32)
    assert algo.optimization_step == 5 and int(algo.policy.num_updates) == 5  # the offline phase, whole
    # the state statistics are the dataset's (as lerobot-o2o-train fits them to the demos)
    raw = torch.cat([offline.states[k][:100] for k in algo.policy.config.state_keys], -1)
    assert torch.allclose(algo.policy.state_input.mean[:16], raw.mean(0), atol=1e-5)
    stats = algo.update(it)  # no online transition yet: the last offline step again, on the dataset
    assert stats.extra["schedule_t"] == 5 and algo.env_steps == 0
    for _ in range(3):  # the actor's first transitions arrive
        s = {"observation.state": torch.zeros(1, 10), "observation.environment_state": torch.zeros(1, 6)}
        online.add(s, torch.zeros(1, 4), -1.0, s, False, False)
    raw_batch = next(it)  # a young buffer gives fewer samples than asked: is_demo still matches
    assert len(raw_batch["is_demo"]) == len(raw_batch["action"]) == 3 + 8
    assert raw_batch["is_demo"].sum() == 8
    stats = algo.update(it)
    assert stats.extra["schedule_t"] == 5 + 3 and np.isfinite(stats.losses["critic_loss"])
    assert algo.policy.schedule.phase(int(stats.extra["schedule_t"])) == "transition"


def test_a_resumed_run_gets_the_policy_back_from_the_algorithm_state(rl):
    a, b = tiny_algorithm(rl), tiny_algorithm(rl)
    it = a.configure_data_iterator(Mixer(buffer(0, 1), buffer(60, 0)), batch_size=16)
    a.update(it)
    b.load_state_dict(a.state_dict())
    for key, value in a.policy.state_dict().items():
        assert torch.equal(value, b.policy.state_dict()[key]), key


def test_her_without_its_task_and_a_missing_dataset_are_refused_in_one_line(rl):
    from lerobot_o2o.errors import ConfigError

    with pytest.raises(
        ConfigError, match=r"her_ratio=0.8 relabels goals with the task's reward: set --algorithm"
    ):
        tiny_algorithm(rl, task=None)  # (the Reach config's her_ratio 0.8)
    with pytest.raises(ConfigError, match="offline_steps=5 needs the demos"):
        tiny_algorithm(rl).configure_data_iterator(Mixer(buffer(0, 1), None), batch_size=8)


def episodes_buffer(optimize_memory: bool, episodes: int = 3, length: int = 5, running: int = 2):
    """Reach-like transitions: gripper = (episode, step, 0), goal (9, 9, 9); whole episodes end with the flag
    (done for a dataset, truncated online), then a running episode of ``running`` steps."""
    from lerobot.rl.buffer import ReplayBuffer

    keys = ["observation.state", "observation.environment_state"]
    buf = ReplayBuffer(capacity=100, device="cpu", state_keys=keys, optimize_memory=optimize_memory)

    def obs(e, t):
        grip = torch.zeros(1, 10)
        grip[0, :2] = torch.tensor([e, t])
        return {
            "observation.state": grip,
            "observation.environment_state": torch.tensor([[0, 0, 0, 9, 9, 9.0]]),
        }

    for e in range(episodes + 1):
        for t in range(length if e < episodes else running):
            last = t == length - 1
            buf.add(
                obs(e, t),
                torch.zeros(1, 4),
                -1.0,
                obs(e, t + 1),
                last and not optimize_memory,
                last and optimize_memory,
            )
    return buf


@pytest.mark.parametrize("optimize_memory", [True, False], ids=["online", "dataset"])
def test_her_relabels_with_a_goal_achieved_later_in_the_same_episode(optimize_memory):
    from lerobot_o2o.lerobot_rl.hindsight import LeRobotHindsight, sample

    buf = episodes_buffer(optimize_memory)
    her = LeRobotHindsight(
        1.0, "observation.state", lambda a, g: -(np.linalg.norm(a - g, axis=-1) > 0.05).astype(np.float32)
    )
    g, count = torch.Generator().manual_seed(0), 0
    for _ in range(25):  # (LeRobot's sampling draws at most the buffer's size per batch)
        batch, idx = sample(buf, 64, g)
        state = {k: v.clone() for k, v in batch["state"].items()}
        her.relabel(buf, batch, idx, g)
        goal = batch["state"]["observation.environment_state"][:, 3:6]
        assert torch.equal(goal, batch["next_state"]["observation.environment_state"][:, 3:6])
        relabelled = (goal != 9).any(1)
        episode, step = state["observation.state"][:, 0], state["observation.state"][:, 1]
        # every goal is the gripper of a later observation of the sample's own episode (its next one included)
        assert torch.equal(goal[relabelled, 0], episode[relabelled])
        last_seen = 4 if optimize_memory else 5  # (a dataset's last frame keeps its next observation)
        assert (goal[relabelled, 1] > step[relabelled]).all() and (goal[relabelled, 1] <= last_seen).all()
        # online, an episode's last step has no next observation stored: it is the only one left as it was
        assert (relabelled | (step == 4)).all() if optimize_memory else relabelled.all()
        assert (batch["reward"][relabelled] == -(goal[relabelled, 1] != step[relabelled] + 1).float()).all()
        count += int(relabelled.sum())
    assert count > 300


def test_a_state_datasets_transitions_come_from_its_table_equal_to_lerobots(rl, tiny_lerobot_dataset):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.rl.buffer import ReplayBuffer

    repo_id, root = tiny_lerobot_dataset
    dataset = LeRobotDataset(repo_id, root=root, video_backend="pyav")
    fast = ReplayBuffer._lerobotdataset_to_transitions(dataset, ["observation.state"])
    slow = ReplayBuffer._lerobotdataset_to_transitions.upstream(dataset, ["observation.state"])
    assert len(fast) == len(slow) == 10
    for f, s in zip(fast, slow, strict=True):
        assert (f["done"], f["truncated"], f["reward"]) == (
            s["done"],
            s["truncated"],
            pytest.approx(s["reward"]),
        )
        assert torch.equal(f["action"], s["action"])
        for part in ("state", "next_state"):
            assert torch.equal(f[part]["observation.state"], s[part]["observation.state"])


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(path: Path, text: str, timeout: float, process: subprocess.Popen, after: int = 0) -> str:
    """Wait until ``text`` is in the log at ``path`` past its first ``after`` characters."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        log = path.read_text(errors="replace") if path.exists() else ""
        if text in log[after:]:
            return log
        if process.poll() is not None:
            break
        time.sleep(0.5)
    raise AssertionError(f"{text!r} not in {path} after {timeout} s:\n{log[-3000:]}")


@pytest.mark.slow
def test_learner_and_actor_over_localhost_grpc_train_checkpoint_and_resume(rl, tmp_path):
    pytest.importorskip("grpc")
    out = tmp_path / "run"
    args = [
        f"--config_path={CONFIG}",
        f"--output_dir={out}",
        f"--dataset.root={ROOT / 'datasets' / 'reach_expert'}",
        f"--policy.actor_learner_config.learner_port={free_port()}",
        "--policy.online_steps=100",
        "--policy.online_buffer_capacity=100",
        "--policy.offline_steps=50",
        "--policy.transition_steps=100",
        "--policy.hidden_dims=[32,32]",
        "--batch_size=32",
        "--save_freq=100",
        "--log_freq=50",
        "--policy.eval_every=50",
        "--policy.eval_episodes=1",
    ]
    env = {**os.environ, "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1"}
    learner_cmd = [
        sys.executable,
        "-m",
        "lerobot.rl.learner",
        "--policy.discover_packages_path=lerobot_policy_o2o",
    ]
    logs = tmp_path / "learner.log"
    learner = subprocess.Popen(
        [*learner_cmd, *args], cwd=tmp_path, env=env, stdout=logs.open("w"), stderr=subprocess.STDOUT
    )
    # the actor starts beside the learner (its start-up overlaps the learner's): it retries the connection
    # until the learner's gRPC server is up, as LeRobot's actor does
    actor = subprocess.Popen(
        [sys.executable, "-m", "lerobot_o2o.lerobot_rl.actor", *args],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=(tmp_path / "actor.err").open("w"),
    )
    try:
        assert actor.wait(timeout=300) == 0, (tmp_path / "actor.err").read_text()[-3000:]
        actor_log = (Path(f"{out}_actor") / "logs" / "actor_o2o_td3_reach.log").read_text()
        # its first env step came after the learner's end-of-offline weights (the hand-over), though
        # it may have received earlier ones while it waited
        acting = re.search(r"acting from update (\d+) \(env step 0\)", actor_log)
        assert acting and int(acting.group(1)) >= 50, actor_log[-2000:]
        assert "[ACTOR] step 100:" in actor_log  # 100 env steps, 2 episodes
        # it evaluated the weights it held at the hand-over and every 50 env steps, as lerobot-o2o-train does
        rows = [json.loads(r) for r in (Path(f"{out}_actor") / "eval.jsonl").read_text().splitlines()]
        assert [(r["env_step"], r["episodes"]) for r in rows] == [(0, 1), (50, 1), (100, 1)]
        assert rows[0]["update"] >= 50 and all(0 <= r["success"] <= 1 and "mean_return" in r for r in rows)
        # a checkpoint begun after the actor's last transition, so that it holds them, and finished (its
        # dataset written: LeRobot logs "Resume training" then)
        begun = len(logs.read_text(errors="replace"))
        log = wait_for(logs, "Checkpoint policy after step", 120, learner, after=begun)
        wait_for(
            logs, "Resume training", 120, learner, after=log.index("Checkpoint policy after step", begun)
        )
        assert "Unhandled exception" not in logs.read_text()  # (LeRobot's learner logs a failed loop so)
    finally:
        actor.kill()
        learner.send_signal(signal.SIGINT)
        learner.wait(timeout=60)
    last = out / "checkpoints" / "last"
    assert (last / "pretrained_model" / "model.safetensors").is_file()
    assert (last / "algorithm" / "model.safetensors").is_file()
    # the transitions the actor streamed are the learner's online buffer, saved with the checkpoint
    info = json.loads((out / "dataset" / "meta" / "info.json").read_text())
    assert 0 < info["total_frames"] <= 100
    step = json.loads((last / "training_state" / "training_step.json").read_text())["step"]
    resumed = subprocess.Popen(
        [*learner_cmd, *args, "--resume=true"],
        cwd=tmp_path,
        env=env,
        stdout=(tmp_path / "resumed.log").open("w"),
        stderr=subprocess.STDOUT,
    )
    try:
        wait_for(tmp_path / "resumed.log", f"Resuming from step {step}", 180, resumed)
        wait_for(
            tmp_path / "resumed.log", f"Number of optimization step: {step // 50 * 50 + 50}", 120, resumed
        )
    finally:
        resumed.send_signal(signal.SIGINT)
        resumed.wait(timeout=60)


def test_the_actor_counts_how_far_it_is_ahead_of_the_learners_online_updates():
    from lerobot_o2o.lerobot_rl.actor import steps_ahead

    assert steps_ahead(0, 2000, 2000) == 0  # the hand-over's weights: the first step is allowed
    assert steps_ahead(800, 2300, 2000) == 500  # 800 env steps against 300 online updates
    assert steps_ahead(100, 2500, 2000) == -400  # the learner ahead (more than one update per env step)


def test_the_actors_evaluations_come_every_eval_every_env_steps_and_a_resumed_actor_skips_those_it_has(
    tmp_path,
):
    from types import SimpleNamespace

    from lerobot.policies import make_pre_post_processors

    import lerobot_policy_o2o  # noqa: F401
    from lerobot_o2o.lerobot_rl.actor import Acting, Evaluation
    from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy

    model = ROOT / "models" / "reach_state"
    policy = O2OTD3Policy.from_pretrained(model).eval()
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(model))
    cfg = SimpleNamespace(
        output_dir=tmp_path,
        policy=SimpleNamespace(eval_every=100, eval_episodes=2, eval_seed=100_000),
        env=SimpleNamespace(task="reach", image_size=None, camera_rig=None),
    )

    def steps():
        return [json.loads(r)["env_step"] for r in (tmp_path / "eval.jsonl").read_text().splitlines()]

    acting = Acting(policy, pre, post)
    evaluation = Evaluation(cfg, acting)
    for step in (0, 50, 100, 150):  # episode ends
        evaluation.at(step, 7)
    evaluation.at(150, 7, final=True)
    evaluation.close()
    assert steps() == [0, 100, 150]
    resumed = Evaluation(cfg, acting)  # restarted at the learner's clock, 100
    for step in (100, 150, 200):
        resumed.at(step, 9)
    resumed.close()
    assert steps() == [0, 100, 150, 200]
    row = json.loads((tmp_path / "eval.jsonl").read_text().splitlines()[-1])
    assert row["episodes"] == 2 and row["update"] == 9 and row["success"] == 1.0


SAC_CONFIG = ROOT / "configs" / "lerobot_rl" / "sac" / "pick_and_place.json"


def test_the_actor_drives_lerobots_sac_as_lerobots_actor_does(rl, tmp_path, monkeypatch):
    """A LeRobot policy that is not this package's (0.6.1's SAC: ``gaussian_actor``) acts from the weights the
    learner pushed, through its own pre- and postprocessor; the transitions carry raw observations (the
    learner normalises its batches) and the executed actions; it is evaluated as O2O-TD3 is."""
    from queue import Queue
    from threading import Event

    import draccus
    from lerobot.policies import make_policy
    from lerobot.rl.algorithms.factory import make_algorithm
    from lerobot.rl.train_rl import TrainRLServerPipelineConfig
    from lerobot.transport.utils import bytes_to_python_object, bytes_to_transitions, state_to_bytes

    from lerobot_o2o.lerobot_rl.actor import act
    from lerobot_o2o.lerobot_rl.configuration_o2o_td3_rl import O2OTD3RLConfig

    monkeypatch.setattr(O2OTD3RLConfig, "eval_episodes", 2)  # (the evaluation defaults such a config takes)
    args = [f"--config_path={SAC_CONFIG}", f"--output_dir={tmp_path / 'run'}", "--policy.online_steps=60"]
    cfg = draccus.parse(TrainRLServerPipelineConfig, args=args)
    cfg.validate()
    # the learner's side: weights whose Gaussian is a point at tanh(0.5) in every action dimension
    learner = make_algorithm(cfg.algorithm, make_policy(cfg.policy, env_cfg=cfg.env))
    head = learner.policy.actor
    with torch.no_grad():
        head.mean_layer.weight.zero_(), head.mean_layer.bias.fill_(0.5)
        head.std_layer.weight.zero_(), head.std_layer.bias.fill_(-30.0)  # (clamped to std_min)
    learner.optimization_step = 7
    parameters, transitions, interactions = Queue(), Queue(), Queue()
    parameters.put(state_to_bytes(learner.get_weights()))  # as the learner pushes them
    act(cfg, Event(), parameters, transitions, interactions)

    sent = [t for _ in range(transitions.qsize()) for t in bytes_to_transitions(transitions.get())]
    assert len(sent) == 60
    actions = torch.cat([t["action"] for t in sent])
    # the learner's weights, unnormalised by the postprocessor (the demos' actions span [-1, 1]); 0.6.1's
    # Gaussian takes its scale as the covariance, so std_min 1e-5 samples with a std of ~0.003
    torch.testing.assert_close(actions, torch.full_like(actions, math.tanh(0.5)), atol=0.03, rtol=0)
    assert abs(actions.mean().item() - math.tanh(0.5)) < 2e-3
    state = sent[0]["state"]
    assert set(state) == {"observation.state", "observation.environment_state"}
    assert state["observation.state"][0, 0] > 1.0  # the gripper's x in metres: raw, not min-max normalised
    episode_end = bytes_to_python_object(interactions.get())
    assert episode_end["Interaction step"] == 50 and interactions.empty()
    rows = [json.loads(r) for r in (Path(f"{tmp_path / 'run'}") / "eval.jsonl").read_text().splitlines()]
    assert [(r["env_step"], r["update"], r["episodes"]) for r in rows] == [(0, 7, 2), (60, 7, 2)]

    # a learner without the plugin's shims sends no update count: one line, not a wait for ever
    weights = learner.get_weights()
    del weights["optimization_step"]
    parameters.put(state_to_bytes(weights))
    cfg.output_dir = tmp_path / "again"
    with pytest.raises(SystemExit, match=r"carry no update count: start it with --policy\.discover_packages"):
        act(cfg, Event(), parameters, Queue(), Queue())


def test_the_sac_configs_normalisation_stats_are_its_demos_and_the_rest_lerobots_defaults():
    config = json.loads(SAC_CONFIG.read_text())
    stats = json.loads((ROOT / config["dataset"]["root"] / "meta" / "stats.json").read_text())
    given = config["policy"]["dataset_stats"]
    assert set(given) == {"observation.state", "observation.environment_state", "action"}
    for key, value in given.items():
        assert value == {"min": stats[key]["min"], "max": stats[key]["max"]}, key
    assert config["algorithm"] == {"type": "sac"}  # LeRobot's SAC as it ships
    assert (
        config["env"]
        == json.loads((ROOT / "configs" / "lerobot_rl" / "pick_and_place.json").read_text())["env"]
    )


def test_the_head_to_head_cell_script_finds_each_algorithms_config_and_names_the_missing_ones():
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "lerobot_rl_cell", ROOT / "benchmarks" / "lerobot_rl_cell.py"
    )
    cell = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cell)
    assert cell.config_path("pick_and_place", "o2o_td3") == CONFIG.with_name("pick_and_place.json")
    assert cell.config_path("pick_and_place", "sac") == SAC_CONFIG
    with pytest.raises(SystemExit, match=r"no sac config for reach .*: there are \['pick_and_place'\]"):
        cell.config_path("reach", "sac")
