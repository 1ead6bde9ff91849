"""The model card (``README.md``) saved with every trained policy: what it is, how it was trained, how it
scored, and how to evaluate it — what a reader of ``models/`` or the Hub sees first."""

from __future__ import annotations

import shlex
from typing import Any

from lerobot_o2o.envs.configs import lerobot_env_args

STAGES_HELP = "the share of evaluation episodes that reached each stage at some step; docs/method.md"


def model_card(
    config: dict[str, Any], rows: list[dict[str, Any]], provenance: list[dict[str, Any]] | dict[str, Any]
) -> str:
    """Markdown with Hub front matter from the run's resolved config, its eval rows and its provenance (the
    entries of its ``provenance.json``: one per process that trained it)."""
    policy, task = config["policy"], config["task"]
    provenance = [provenance] if isinstance(provenance, dict) else provenance  # (one entry, as it once was)
    obs = "pixels" if policy.get("encoder_path") else "state"
    last = rows[-1] if rows else {}
    offline = next((r for r in rows if r["env_step"] == 0), None)
    stages = {k.removeprefix("stage_"): v for k, v in last.items() if k.startswith("stage_")}
    flags = ("--env.type=o2o_fetch", f"--env.task={task}", *lerobot_env_args(policy))
    env_flags = " ".join(shlex.quote(flag) for flag in flags)  # the camera list's brackets are a shell glob
    margin = policy.get("best_of_actors_margin")
    ibrl = (
        "a pure-BC actor beside the RL actor (IBRL)"
        if policy.get("separate_bc_actor")
        else "the better of the RL and the end-of-offline actor (IBRL)"
    ) + (
        f", the RL action only where the critics' mean advantage of it exceeds {margin:g} std"
        if margin
        else ""
    )
    techniques = [
        name
        for name, on in (
            ("hindsight goals (HER)", policy.get("her_ratio")),
            (ibrl, policy.get("best_of_actors")),
            ("a Q-filtered BC term", policy.get("bc_q_filter")),
            (f"{policy.get('num_critics', 2)} LayerNorm critics", policy.get("critic_layer_norm")),
            ("relative block and goal positions", policy.get("relative_positions") and obs == "state"),
            # from pixels only the goal (a command vector) is a position the policy reads
            (
                "the goal's position relative to the gripper",
                policy.get("relative_positions") and obs == "pixels",
            ),
        )
        if on
    ]
    lines = [
        "---",
        "library_name: lerobot",
        "tags: [lerobot, robotics, reinforcement-learning, offline-to-online, fetch, " + policy["type"] + "]",
        "---",
        "",
        f"# {policy['type']} on Fetch {task} ({obs})",
        "",
        f"A LeRobot policy trained by `lerobot-o2o-train` on the {task} task from {obs} observations: "
        f"{policy.get('offline_steps')} offline updates on the demos of `{config['dataset'].get('repo_id')}`, "
        f"then {last.get('env_step', 0)} online env steps"
        + (f" ({utd} updates each)" if (utd := config.get("updates_per_step", 1)) > 1 else "")
        + (f" with {', '.join(techniques)}" if techniques else "")
        + ". "
        + goal_setting(policy),
        "",
        "## Evaluation",
        "",
        f"Deterministic episodes on reset seeds {config['eval']['seed']}+, success at the final step:",
        "",
        "| when | episodes | success | success at any step |",
        "|---|---|---|---|",
    ]
    if offline is not None:
        lines.append(
            f"| end of the offline phase | {offline['episodes']} | {offline['success']:.0%} | "
            f"{offline['success_any']:.0%} |"
        )
    if last:
        lines.append(
            f"| after {last['env_step']} online env steps (this policy) | {last['episodes']} | "
            f"{last['success']:.0%} | {last['success_any']:.0%} |"
        )
    if stages:
        lines += ["", f"Stages of this policy's episodes ({STAGES_HELP}): "]
        lines[-1] += ", ".join(f"{name} {value:.0%}" for name, value in stages.items()) + "."
    lines += [
        "",
        "Evaluate it with LeRobot:",
        "",
        "```bash",
        f"lerobot-eval --policy.path=<this folder or repo> {env_flags} --eval.n_episodes=20 "
        "--eval.batch_size=1 --policy.device=cpu",
        "```",
        "",
        "## Training",
        "",
        f"Seed {config['seed']}; the full resolved config is `train_config.json` beside the run's results. "
        + (
            " ".join(_origin(entry) for entry in provenance)
            or "The code's commit was not recorded with this run."
        ),
        "",
    ]
    return "\n".join(lines)


def goal_setting(policy: dict[str, Any]) -> str:
    """How the policy is given the episode's goal (the two settings of pixel runs; a state has it)."""
    if not policy.get("encoder_path"):
        return "The goal is part of its state input."
    if policy.get("goal_vector"):
        return "The goal reaches it as a command vector (the xyz a user gives; its views draw no goal)."
    goal_view = "observation.images.goal" in (policy.get("input_features") or {})
    seen = (
        "the goal-aware view and the goal drawn in the scene" if goal_view else "the goal drawn in the scene"
    )
    return f"The goal reaches it only through the cameras ({seen})."


def _origin(entry: dict[str, Any]) -> str:
    commit = entry.get("git_commit") or "an unrecorded commit"
    dirty = " (with uncommitted changes)" if entry.get("git_dirty") else ""
    return (
        f"From online step {entry.get('from_env_step', 0)}: package {entry.get('package_version')}, "
        f"commit `{commit}`{dirty}."
    )
