"""What a run is made of, from its config and its dataset: the inputs the policy reads (checked before any
work), the policy, the env factory, the online collector and HER's relabelling spec."""

from __future__ import annotations

import dataclasses
import functools
import json
from pathlib import Path
from typing import Any

from lerobot.configs import PreTrainedConfig

from lerobot_o2o.envs.cameras import check_views_hide_goal, check_views_show_goal
from lerobot_o2o.envs.state import BLOCK_COLUMNS, GOAL_COLUMNS, GRIPPER_COLUMNS
from lerobot_o2o.errors import ConfigError, InputNotFoundError, WeightsMismatchError
from lerobot_o2o.policies.feature_config import STATE_KEYS
from lerobot_o2o.rl.buffer import Hindsight
from lerobot_o2o.rl.collector import EnvProcess, LocalEnv
from lerobot_o2o.rl.config import TrainConfig
from lerobot_o2o.rl.evaluate import make_policy_env


def select_inputs(cfg: TrainConfig, dataset) -> None:
    """Set the policy's input and output features from the dataset: the encoder's cameras (from pixels) or
    the state features; each mismatch with the dataset, the encoder or the env is one line here."""
    from lerobot.utils.feature_utils import dataset_to_policy_features

    from lerobot_o2o.data.load import check_dataset_rig, check_dataset_values, check_env_shapes

    pcfg = cfg.policy
    features = dataset_to_policy_features(dataset.meta.features)
    if cfg.rendered_hindsight:
        check_views_show_goal(encoder_setting(pcfg, "cameras") if pcfg.uses_pixels else [], cfg.camera_rig)
    if pcfg.uses_pixels:
        keep = [f"observation.images.{c}" for c in encoder_setting(pcfg, "cameras")]
        missing = [k for k in keep if k not in features]
        if missing:
            raise ConfigError(
                f"the encoder reads {missing}, which dataset {cfg.dataset.repo_id!r} does not have "
                f"(it has {sorted(k for k in features if k.startswith('observation.images.'))}): pass "
                "an encoder pretrained on this dataset's cameras (lerobot-o2o-pretrain)"
            )
        check_dataset_rig(dataset, cfg.camera_rig, encoder_setting(pcfg, "camera_rig"))
        if getattr(pcfg, "her_ratio", 0.0) and pcfg.goal_vector:
            check_views_hide_goal(encoder_setting(pcfg, "cameras"), cfg.camera_rig)
        keep += ["observation.state"] if pcfg.use_agent_pos else []
        if pcfg.reads_environment_state:
            if "observation.environment_state" not in features:
                field_name = next(
                    f
                    for f in ("goal_vector", "privileged_critic", "privileged_environment_state")
                    if getattr(pcfg, f)
                )
                raise ConfigError(
                    f"{field_name} needs observation.environment_state, which dataset "
                    f"{cfg.dataset.repo_id!r} does not have (lerobot-o2o-record stores it)"
                )
            keep.append("observation.environment_state")
    else:
        keep = [k for k in STATE_KEYS if k in features]
        if not keep:
            raise ConfigError(
                f"dataset {cfg.dataset.repo_id!r} has none of {list(STATE_KEYS)}, which the state mode "
                f"reads (its features: {sorted(features)}): record them, or train from pixels with "
                "--policy.encoder_path"
            )
    check_env_shapes(dataset, cfg.task, [k for k in keep if k in STATE_KEYS])
    check_dataset_values(dataset, [k for k in keep if k in STATE_KEYS])
    pcfg.input_features = {k: features[k] for k in keep}
    pcfg.output_features = {"action": features["action"]}


def encoder_setting(pcfg, name: str):
    """A field of the policy's encoder config: ``cameras`` (the views it was pretrained on, e.g. no goal
    view for the no-GSI ablation) or ``camera_rig`` (the rig of those frames; None: not recorded)."""
    if pcfg.encoder_config is not None:
        return pcfg.encoder_config.get(name)
    from lerobot_o2o.encoders.checkpoint import load_encoder_config

    return getattr(load_encoder_config(pcfg.encoder_path), name)  # the weights load once, in the policy


def make_policy(cfg: TrainConfig, dataset):
    """The policy of ``cfg.policy`` on the dataset's statistics, or ``--init_from``'s, on its device."""
    from lerobot_o2o.policies import policy_class

    pcfg = cfg.policy
    cls = policy_class(pcfg)
    policy = (
        init_policy(cls, cfg.init_from, pcfg)
        if cfg.init_from
        else cls(pcfg, dataset_stats=dataset.meta.stats)
    )
    return policy.to(pcfg.device)


def init_policy(cls: type, path: str, pcfg: PreTrainedConfig) -> Any:
    """``--init_from``'s policy (a lerobot-train checkpoint's pretrained_model folder) under this run's
    policy settings, or one line naming the settings that make its networks not fit."""
    folder = Path(path)
    if not (folder / "config.json").is_file():
        raise InputNotFoundError(
            f"--init_from={path}: no policy there (no config.json): give the pretrained_model folder of a "
            "lerobot-train checkpoint, e.g. <its output_dir>/checkpoints/last/pretrained_model"
        )
    try:
        return cls.from_pretrained(folder, config=pcfg)
    except WeightsMismatchError:  # (policies/loading.py: a tensor's shape, or a tensor missing or extra)
        saved = json.loads((folder / "config.json").read_text())
        ours = json.loads(json.dumps(dataclasses.asdict(pcfg), default=str))
        differ = [
            f"{k}: {saved[k]} there, {ours[k]} here"
            for k in sorted(saved.keys() & ours.keys())
            if not isinstance(saved[k], dict) and saved[k] != ours[k]
        ]
        raise ConfigError(
            f"--init_from={path}: its networks do not fit this run's policy settings "
            f"({'; '.join(differ[:8]) or 'the input features'}{'; ...' if len(differ) > 8 else ''}): "
            "train it with lerobot-train under the same --policy settings as this run, or give this run "
            "the checkpoint's"
        ) from None


def env_factory(cfg: TrainConfig, dataset) -> functools.partial:
    """Builds the task env at the dataset's image size (see ``make_policy_env``); pickles, for the env and
    eval processes."""
    pcfg = cfg.policy
    size = dataset.meta.features[pcfg.camera_keys[0]]["shape"][0] if pcfg.uses_pixels else None
    return functools.partial(
        make_policy_env, cfg.task, pcfg, size, pcfg.reads_environment_state, cfg.camera_rig
    )


def uses_env_process(cfg: TrainConfig) -> bool:
    """``env_process``, or for None (auto) whether the policy reads pixels."""
    return cfg.policy.uses_pixels if cfg.env_process is None else cfg.env_process


def background_eval(cfg: TrainConfig) -> bool:
    """``eval.background``, or for None (auto) whether the online env has a process of its own."""
    return uses_env_process(cfg) if cfg.eval.background is None else cfg.eval.background


def make_collector(cfg: TrainConfig, factory: functools.partial) -> LocalEnv | EnvProcess:
    """The online env: in its own process (``env_process``; auto: from pixels) or in this one."""
    if not uses_env_process(cfg):
        return LocalEnv(factory())
    return EnvProcess(factory, num_eval_envs=0 if background_eval(cfg) else cfg.eval.episodes // 2)


def make_hindsight(policy, task: str, eval_envs: list) -> Hindsight | None:
    """HER's relabelling spec from the policy's config (``her_ratio``), rewards from the env's own
    ``compute_reward``."""
    pcfg = policy.config
    ratio = getattr(pcfg, "her_ratio", 0.0)
    if not ratio:
        return None
    state_input = policy.state_input
    if pcfg.achieved_goal == "block":
        achieved = state_input.columns("observation.environment_state", BLOCK_COLUMNS)
    else:
        achieved = state_input.columns("observation.state", GRIPPER_COLUMNS)
    desired = state_input.columns("observation.environment_state", GOAL_COLUMNS)
    from lerobot_o2o.envs import O2OFetchEnv

    # (any env of the task computes it: a camera-less one when the eval envs live in another process)
    env = eval_envs[0].unwrapped if eval_envs else O2OFetchEnv(task, obs_type="state")
    return Hindsight(ratio, achieved, desired, env.compute_reward)
