"""The demos in a run: every episode into the replay buffer as frames and transitions, and the simulator
states along them that ``demo_reset_ratio`` starts online episodes from."""

from __future__ import annotations

import logging

import numpy as np
import torch

from lerobot_o2o.data.load import numeric_columns
from lerobot_o2o.errors import ConfigError
from lerobot_o2o.rl.config import TrainConfig

log = logging.getLogger(__name__)


def load_demos(dataset, policy, preprocessor, featurizer, buffer, fit_statistics: bool) -> None:
    """Every dataset episode becomes frames and transitions t -> t+1 (the last frame has no successor);
    ``fit_statistics``: fit the policy's state statistics to the demo frames (a pretrained policy keeps its
    own)."""
    from lerobot_o2o.utils.progress import progress

    keys = list(policy.config.input_features)
    pixels = policy.config.uses_pixels
    columns = numeric_columns(dataset, ["episode_index", "action", "next.reward", *([] if pixels else keys)])
    episodes = columns["episode_index"]
    actions = np.asarray(columns["action"], dtype=np.float32)
    rewards = np.asarray(columns["next.reward"], dtype=np.float32).reshape(-1)
    for ep in progress(np.unique(episodes), desc="encode demos", unit="ep"):
        rows = np.flatnonzero(episodes == ep)
        if pixels:  # decode the episode's images
            items = [dataset[int(i)] for i in rows]
            raw = {k: torch.stack([it[k] for it in items]) for k in keys}
        else:  # states only: the columns, no frame decoded
            raw = {k: torch.as_tensor(np.asarray(columns[k][rows], dtype=np.float32)) for k in keys}
        batch = preprocessor(raw)
        frame_ids = buffer.add_frames(*featurizer.frames(batch))
        for j in range(len(rows) - 1):
            buffer.add_transition(
                frame_ids[j], actions[rows[j]], rewards[rows[j]], frame_ids[j + 1], False, demo=True
            )
    log.info("demo buffer: %d transitions from %d episodes", buffer.size, len(np.unique(episodes)))
    if fit_statistics:
        raw = torch.as_tensor(buffer.states[: buffer.num_frames])
        policy.state_input.fit(raw)  # exact statistics of the demo frames, relative positions too


def demo_starts(cfg: TrainConfig, dataset) -> list[dict[str, np.ndarray]]:
    """The simulator states along the demos that ``demo_reset_ratio`` starts episodes from (none at 0):
    each demo replayed from its recorded reset seed, as far as the replay matches the recording."""
    if not cfg.demo_reset_ratio:
        return []
    from lerobot_o2o.envs import O2OFetchEnv
    from lerobot_o2o.envs.demo_states import replay_states

    meta, name = dataset.meta.episodes, cfg.dataset.repo_id
    if "seed" not in meta.column_names:
        raise ConfigError(
            f"--demo_reset_ratio={cfg.demo_reset_ratio} replays each demo from its reset seed, which "
            f"dataset {name!r} does not record (the episodes' 'seed' that lerobot-o2o-record writes): "
            "pass --demo_reset_ratio=0"
        )
    names = {"agent_pos": "observation.state", "environment_state": "observation.environment_state"}
    columns = numeric_columns(dataset, ["episode_index", "action", *names.values()])
    episode_index = columns["episode_index"]
    actions = np.asarray(columns["action"], dtype=np.float32)
    recorded = {k: columns[c] for k, c in names.items() if c in columns}
    env = O2OFetchEnv(cfg.task, obs_type="state", render_mode=None, camera_rig=cfg.camera_rig)
    starts: list[dict[str, np.ndarray]] = []
    try:
        for episode, seed in zip(meta["episode_index"], meta["seed"], strict=True):
            rows = np.flatnonzero(episode_index == episode)
            states, deviation = replay_states(
                env, int(seed), actions[rows], {k: v[rows] for k, v in recorded.items()}
            )
            if not states:
                raise ConfigError(
                    f"demo episode {episode} of dataset {name!r} does not start where its recorded seed "
                    f"{seed} resets the {cfg.task} env (off by {deviation:.3g}): it was recorded in "
                    "another simulator or task; pass --demo_reset_ratio=0"
                )
            if len(states) < len(rows):
                log.warning(
                    "demo episode %d: its replay leaves the recording (by %.3g) at frame %d of %d; the "
                    "states before that are demo starts",
                    episode,
                    deviation,
                    len(states),
                    len(rows),
                )
            starts += states
    finally:
        env.close()
    log.info("demo starts: %d states along %d demos", len(starts), len(meta))
    return starts
