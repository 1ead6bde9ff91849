"""The env and evaluation processes: the same run and eval log as in one process, the collection ceiling
reported, and a clear error naming the process when one fails or dies."""

import json

import numpy as np
import pytest
import torch
from policy_helpers import state_config, state_policy
from trainer_helpers import small_config, train_killed_at_update

import lerobot_policy_o2o  # noqa: F401  (registers o2o_td3)
from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config


@pytest.mark.slow
def test_the_env_in_its_own_process_gives_the_same_run_and_reports_the_collection_ceiling(
    smoke_run, tmp_path
):
    # the smoke run steps its env in this process (auto, from true state); here a child process steps it,
    # overlapped with the updates, and the mid-episode checkpoint (env step 30) snapshots it through the pipe
    from lerobot_o2o.rl.trainer import train

    cfg = small_config(tmp_path / "run", env_process=True)
    out = train(cfg)
    rows = [json.loads(line) for line in (out / "eval.jsonl").read_text().splitlines()]
    uninterrupted = [json.loads(line) for line in (smoke_run / "eval.jsonl").read_text().splitlines()]
    assert rows == uninterrupted
    summary = json.loads((out / "summary.json").read_text())
    local = json.loads((smoke_run / "summary.json").read_text())
    assert summary["env_process"] is True and local["env_process"] is False
    for s in (summary, local):  # render+physics alone is faster than the whole loop
        assert s["env_ceiling_steps_per_s"] > s["collection_env_steps_per_s"] >= s["online_env_steps_per_s"]
        assert 0 < s["collection_share"] < 1


@pytest.mark.slow
def test_a_failing_env_process_says_what_failed():
    import functools

    from lerobot_o2o.rl.collector import EnvProcess
    from lerobot_o2o.rl.evaluate import make_policy_env

    cfg = state_config(O2OTD3Config)
    env = EnvProcess(functools.partial(make_policy_env, "reach", cfg))
    try:
        env.reset(seed=0)
        env.step_async(np.zeros(3))  # the env wants (4,) actions
        with pytest.raises(RuntimeError, match=r"(?s)failed in 'step'.*shape \(4,\)"):
            env.step_wait()
        env.step_async(np.zeros(4))  # and it still serves the next step
        assert env.step_wait()[0]["agent_pos"].shape == (10,)
    finally:
        env.close()


@pytest.mark.slow
def test_evaluation_episodes_in_the_env_process_equal_those_in_this_one():
    import functools

    from lerobot_o2o.rl.collector import EnvProcess
    from lerobot_o2o.rl.evaluate import evaluate, make_policy_env

    make = functools.partial(make_policy_env, "push", state_config(O2OTD3Config))

    seen: list[np.ndarray] = []

    def act(obs):  # closed loop, toward the block and through it; records what the policy is shown
        seen.append(np.concatenate([obs["agent_pos"], obs["environment_state"]], axis=1))
        toward = obs["environment_state"][:, :3] - obs["agent_pos"][:, :3]
        return np.concatenate([np.clip(20 * toward, -1, 1), np.zeros((len(toward), 1))], axis=1)

    local = evaluate([make(), make(), make()], act, episodes=5, seed=3)
    local_seen, seen[:] = list(seen), []
    process = EnvProcess(make, num_eval_envs=2)
    try:
        split = evaluate([make(), *process.eval_envs()], act, episodes=5, seed=3)
    finally:
        process.close()
    assert split.per_episode == local.per_episode and split.stages == local.stages
    assert set(split.stages) == {"touched", "moved_to_goal", "at_goal"} and split.stages["touched"] > 0
    assert len(seen) == len(local_seen) == 100  # two waves (3 + 2 episodes) of 50 steps
    for a, b in zip(seen, local_seen, strict=True):  # the same observations, step by step, episode by episode
        np.testing.assert_array_equal(a, b)


def _rows_match(rows: list[dict], expected: list[dict]) -> None:
    """Eval rows equal: every episode's outcome exactly, the float means within rounding (the eval process
    acts on one torch thread, the run's may use two)."""
    assert [r.keys() for r in rows] == [r.keys() for r in expected]
    for row, other in zip(rows, expected, strict=True):
        assert row["per_episode"] == other["per_episode"]
        for key, value in row.items():
            if isinstance(value, float):
                assert value == pytest.approx(other[key], rel=1e-5, abs=1e-6), key
            elif key != "per_episode":
                assert value == other[key], key


@pytest.mark.slow
def test_background_evaluations_give_the_same_eval_log_and_a_resume_re_runs_the_one_after_its_checkpoint(
    smoke_run, tmp_path, monkeypatch
):
    # evaluations in their own process while training goes on (auto from pixels; here from true state):
    # killed after the checkpoint at env step 30, which precedes that step's evaluation (then in flight),
    # and resumed: the resumed run evaluates step 30 with the checkpoint's weights, and the whole eval log
    # equals the uninterrupted run's, which evaluated in this process
    from lerobot_o2o.rl import checkpoint
    from lerobot_o2o.rl import trainer as trainer_module

    cfg = small_config(tmp_path / "run")
    cfg.eval.background = True
    train_killed_at_update(cfg, monkeypatch, 20 + 45)
    ckpt = checkpoint.read(tmp_path / "run" / "checkpoint")
    assert ckpt["env_steps"] == 30 and [r["env_step"] for r in ckpt["eval_rows"]] == [0]
    cfg.resume = True
    out = trainer_module.train(cfg)
    rows = [json.loads(line) for line in (out / "eval.jsonl").read_text().splitlines()]
    uninterrupted = [json.loads(line) for line in (smoke_run / "eval.jsonl").read_text().splitlines()]
    assert [r["env_step"] for r in rows] == [0, 30, 60]
    _rows_match(rows, uninterrupted)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["eval_background"] is True and summary["final_success"] == rows[-1]["success"]


@pytest.mark.slow
def test_a_failing_evaluation_process_says_what_failed():
    import functools

    from lerobot_o2o.rl.eval_process import EvalProcess
    from lerobot_o2o.rl.evaluate import make_policy_env

    policy = state_policy()
    process = EvalProcess(functools.partial(make_policy_env, "reach", policy.config), 1, policy.config, None)
    try:
        process.submit("step 7", {"actor.0.weight": torch.zeros(3, 3)}, episodes=1, seed=0)
        with pytest.raises(RuntimeError, match=r"(?s)failed at 'step 7'.*state_dict"):
            process.wait()
        process.submit("step 8", policy.state_dict(), episodes=1, seed=0)  # and it still serves the next
        tag, result, _ = process.wait()
        assert tag == "step 8" and result.episodes == 1
    finally:
        process.close()


@pytest.mark.parametrize("which", ["env", "eval"])
@pytest.mark.slow
def test_a_child_process_that_dies_names_itself_and_the_flag_that_avoids_it(which):
    # the child cannot build its envs (no such task) and dies: the next request says which process exited,
    # with its exit code, and the flag that keeps its work in the trainer's process (not a bare EOFError)
    import functools

    from lerobot_o2o.rl.collector import EnvProcess
    from lerobot_o2o.rl.eval_process import EvalProcess
    from lerobot_o2o.rl.evaluate import make_policy_env

    policy = state_policy()
    make = functools.partial(make_policy_env, "no_such_task", policy.config)
    if which == "env":
        process = EnvProcess(make)
        request, expected = (
            (lambda: process.reset(seed=0)),
            r"env process exited before 'reset'.*--env_process=false",
        )
    else:
        process = EvalProcess(make, 1, policy.config, None)
        request = lambda: (process.submit("step 3", policy.state_dict(), episodes=1, seed=0), process.wait())  # noqa: E731
        expected = r"evaluation process exited (before|while) evaluating 'step 3'.*--eval.background=false"
    try:
        with pytest.raises(RuntimeError, match=rf"(?s){expected}") as error:
            request()
        assert "exit code 1" in str(error.value)
    finally:
        process.close()
