"""A run's files over its life: ``checkpoint/`` (everything a resume needs, the online episode in progress
included, so a killed run goes on exactly), ``offline_checkpoint/`` (the end of the offline phase, for
``--branch_from``), the final LeRobot policy with its model card, and ``provenance.json`` (which code ran
from which env step). Functions of the :class:`~lerobot_o2o.rl.trainer.Trainer` they save and restore."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Any

from lerobot_o2o.errors import ConfigError
from lerobot_o2o.rl import checkpoint
from lerobot_o2o.rl.config import TrainConfig, resolved_config
from lerobot_o2o.utils.io import partial_path, replace_dir, write_json
from lerobot_o2o.utils.provenance import provenance

if TYPE_CHECKING:
    from lerobot_o2o.rl.trainer import Trainer

log = logging.getLogger(__name__)


def save_checkpoint(tr: Trainer) -> None:
    tr.evals.collect(block=True)  # an earlier step's background evaluation belongs in it
    state = {
        "optimizer": tr.optimizer.state_dict(),
        "env_steps": tr.env_steps,
        "rng": checkpoint.rng_state(tr.rng),
        "eval_rows": tr.evals.rows,
        "config": resolved_config(tr.cfg),
        "train_stats": tr.train_stats.state_dict(),
        "episode": _episode_state(tr),
    }
    checkpoint.write(
        tr.out / "checkpoint", state, tr.buffer.state_dict(), lambda folder: save_policy(tr, folder)
    )


def _episode_state(tr: Trainer) -> dict[str, Any] | None:
    """The online episode in progress (None before the first online step): the simulator's state, the
    time limit's count and the buffer frame of the current observation. A run resumed from it takes the
    same next step as the uninterrupted run."""
    if tr.current_frame is None:
        return None
    return {
        "env": tr.collector.call("snapshot"),
        "elapsed_steps": tr.collector.elapsed_steps,
        "frame": tr.current_frame,
        "from_demo": tr.episode_from_demo,
        "trace": tr.trace.state_dict(),  # (rendered_hindsight: the episode so far, for its copy)
    }


def keep_offline_checkpoint(tr: Trainer) -> Path:
    """Copy checkpoint/ (just written at the end of the offline phase) to offline_checkpoint/, atomically."""
    return checkpoint.copy(tr.out / "checkpoint", tr.out / "offline_checkpoint")


def load_checkpoint(tr: Trainer, ckpt: Path | None = None) -> dict[str, list[Any]]:
    """Continue from ``ckpt`` (default: this run's own checkpoint, which must have the same config).

    With ``cfg.branch_from`` any field may differ (returned as {dotted field: [then, now]}) as long as
    the weights and the buffer fit; otherwise only ``online_steps`` under ``--extend``.
    """
    branching = ckpt is not None
    ckpt = ckpt if branching else tr.out / "checkpoint"
    state = checkpoint.read(ckpt)
    defaults = resolved_config(TrainConfig(policy=type(tr.cfg.policy)()))
    diff = checkpoint.check_continuation(
        ckpt,
        state["config"],
        resolved_config(tr.cfg),
        defaults,
        state["env_steps"],
        branching=branching,
        extend=tr.cfg.extend,
    )
    from safetensors.torch import load_file

    try:
        tr.policy.load_state_dict(load_file(ckpt / "policy" / "model.safetensors"))
    except RuntimeError as err:  # only reachable when branching: a resume refuses any change earlier
        raise ConfigError(
            f"the weights in {ckpt} do not fit this config (changed: {', '.join(sorted(diff))}): a branch "
            f"may change training settings, not the networks' shapes or inputs. {str(err)[:300]}"
        ) from err
    settings = [{k: v for k, v in g.items() if k != "params"} for g in tr.optimizer.param_groups]
    tr.optimizer.load_state_dict(state["optimizer"])
    if branching:  # keep Adam's moments, take this config's lr etc. (loading restores the saved ones)
        for group, mine in zip(tr.optimizer.param_groups, settings, strict=True):
            group.update(mine)
    tr.buffer.load_state_dict(checkpoint.read_buffer(ckpt))
    tr.env_steps = state["env_steps"]
    tr.evals.rows = state["eval_rows"]
    checkpoint.set_rng_state(tr.rng, state["rng"])
    if "episode" not in state and state["env_steps"] > 0:  # older: no episode in progress kept
        log.warning(
            "%s predates checkpoints of the online episode in progress: the run goes on with a new "
            "episode, so it is not the uninterrupted run from here on",
            ckpt,
        )
    tr.resumed_episode = state.get("episode")
    tr.trace.load_state_dict((tr.resumed_episode or {}).get("trace"))
    if "train_stats" in state:  # (older checkpoints: the next eval row's train_* cover the resumed part)
        tr.train_stats.load_state_dict(state["train_stats"])
    log.info("resumed from %s at update %d, env step %d", ckpt, tr.t, tr.env_steps)
    return diff


def save_final(tr: Trainer) -> Path:
    """The final policy in LeRobot format under ``policy/``, with its model card, written atomically."""
    from lerobot_o2o.rl.model_card import model_card

    final = tr.out / "policy"
    tmp = partial_path(final)
    shutil.rmtree(tmp, ignore_errors=True)
    save_policy(tr, tmp)
    origin = tr.out / "provenance.json"
    entries = json.loads(origin.read_text()) if origin.is_file() else []
    (tmp / "README.md").write_text(model_card(resolved_config(tr.cfg), tr.evals.rows, entries))
    replace_dir(tmp, final)
    return final


def save_policy(tr: Trainer, folder: Path) -> None:
    # with its processors, so every saved policy (also checkpoint/ and offline_checkpoint/) is a
    # complete LeRobot policy: lerobot-eval --policy.path=RUN/offline_checkpoint/policy runs as is
    tr.policy.save_pretrained(folder)
    tr.preprocessor.save_pretrained(folder)
    tr.postprocessor.save_pretrained(folder)


def rates(tr: Trainer, steps: int, seconds: float, eval_seconds: float, updates: float, env: float) -> dict:
    """The online phase's speed over this process's ``steps`` env steps: end to end, without the time spent
    on evaluations, of the updates, and against the collection ceiling (the training env's own render and
    physics time per step, measured where it runs: the env process or this one)."""
    from lerobot_o2o.rl.collector import EnvProcess

    seconds, ceiling = max(seconds, 1e-9), steps / max(env, 1e-9)
    return {
        "online_env_steps_per_s": steps / seconds,  # end to end, evaluations included
        "collection_env_steps_per_s": steps / max(seconds - eval_seconds, 1e-9),  # evaluations not
        "updates_per_s": steps * tr.cfg.updates_per_step / max(updates, 1e-9),
        "env_ceiling_steps_per_s": ceiling,
        "collection_share": steps / seconds / ceiling,  # the share of the ceiling reached end to end
        "env_process": isinstance(tr.collector, EnvProcess),
        "eval_background": tr.evals.process is not None,
    }


def write_summary(tr: Trainer, seconds: float, started_at: int) -> dict[str, Any]:
    """``summary.json``: the final and end-of-offline success, this process's wall time and threads, and
    the online phase's rates (``Trainer.throughput``)."""
    import torch

    rows = tr.evals.rows
    summary = {
        "final_success": rows[-1]["success"],
        "offline_end_success": next(r["success"] for r in rows if r["env_step"] == 0),
        "seconds": seconds,  # this process's wall time, from env step started_at
        "started_at_env_step": started_at,
        "torch_threads": torch.get_num_threads(),
        **getattr(tr, "throughput", {}),
    }
    write_json(tr.out / "summary.json", summary)
    return summary


def report(summary: dict[str, Any], online_steps: int, out: Path, curve: Path, final: Path) -> str:
    """What a finished run prints: success, rates, where its outputs are."""
    speed = ""
    if "collection_share" in summary:  # (a resumed run that had no online steps left has no rates)
        speed = (
            f"  online: {summary['online_env_steps_per_s']:.1f} env steps/s end to end, "
            f"{summary['updates_per_s']:.1f} updates/s; render+physics alone: "
            f"{summary['env_ceiling_steps_per_s']:.0f} env steps/s ({summary['collection_share']:.0%} reached)\n"
        )
    return (
        f"done: success {summary['final_success']:.0%} after {online_steps} online steps "
        f"(end of offline phase: {summary['offline_end_success']:.0%})\n{speed}"
        f"  eval log: {out / 'eval.csv'}\n  learning curve: {curve}\n  policy (LeRobot format): {final}"
    )


def record_provenance(path: Path, env_step: int) -> None:
    """Append what runs now (package version, git commit, libraries) to the run's ``provenance.json``: one
    entry per process, so a resumed run says which code ran from which env step."""
    entries = json.loads(path.read_text()) if path.is_file() else []
    write_json(path, [*entries, {"from_env_step": env_step, **provenance()}])


def plot_curve(tr: Trainer) -> Path:
    """The run's learning curve (``learning_curve.png``) from its eval log."""
    from lerobot_o2o.rl.curves import plot_learning_curve

    title = f"{tr.policy.config.type} {tr.cfg.task}"
    trans = getattr(tr.policy.config, "transition_steps", 0)
    return plot_learning_curve(tr.evals.rows, tr.out / "learning_curve.png", title, trans)
