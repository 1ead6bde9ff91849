"""Record scripted-expert episodes of a three-camera Fetch task into a LeRobot v3 dataset.

Each frame holds the observation *before* the action (``observation.images.<camera>``, ``observation.state``
= ``agent_pos``, ``observation.environment_state`` = block and goal xyz and, on the block tasks, the block's
rotation and velocities, for the state-observation mode), the action, and what followed it (``next.reward``:
the env's sparse reward, 0 at the goal and -1 otherwise; ``next.done``: True on the episode's last frame —
Fetch episodes end by the 50-step time limit only, so RL code must treat it as truncation, not as a
terminal state).

Per-episode ``success`` (``info["is_success"]`` at the final step), ``success_any`` (at any step) and the
``seed`` the episode was reset with are written into the episode metadata (``meta/episodes``).

The dataset is written into a hidden sibling folder and renamed into place only once it is finalized, so
an interrupted recording never leaves a folder at ``root`` that loads as a complete dataset.
"""

from __future__ import annotations

import json
import logging
import shutil
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from lerobot_o2o.envs import CAMERA_NAMES, TASKS, O2OFetchEnv, check_cameras, check_task
from lerobot_o2o.envs.cameras import DEFAULT_RIG, check_rig
from lerobot_o2o.envs.fetch import MAX_EPISODE_STEPS, RENDER_FPS
from lerobot_o2o.errors import ConfigError, O2OError, OutputExistsError
from lerobot_o2o.utils.io import partial_path, replace_dir

if TYPE_CHECKING:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

log = logging.getLogger(__name__)

RECORDING_INFO = "meta/o2o_recording.json"  # how the dataset was made (read by the card and the Hub push)
STATE_NAMES = ["grip_x", "grip_y", "grip_z", "finger_r", "finger_l"]
STATE_NAMES += ["grip_dx", "grip_dy", "grip_dz", "finger_r_d", "finger_l_d"]  # per-step displacements
ACTION_NAMES = ["dx", "dy", "dz", "gripper"]


@dataclass
class RecordingSpec:
    """What to record (the library-level twin of the CLI config)."""

    task: str = "reach"  # reach | push | pick_and_place
    mode: str = "expert"  # expert (keeps successful episodes only) | non_expert (keeps all)
    num_episodes: int = 10  # episodes kept in the dataset
    seed: int = 0  # episode k (counting attempts) is reset with seed + k
    cameras: list[str] = field(default_factory=lambda: list(CAMERA_NAMES))
    image_size: int = 100  # square render size; the encoder crops curl.crop_size (84) px from it
    camera_rig: str = DEFAULT_RIG  # envs/cameras.py RIGS (written to the recording note; training checks it)
    multisampling: bool = False  # MSAA 4x (~2x render cost)
    max_attempts: int | None = None  # give up after this many episodes (default: 3 * num_episodes + 10)

    def __post_init__(self):
        check_task(self.task)
        self.cameras = list(check_cameras(self.cameras))
        check_rig(self.camera_rig)
        if self.mode not in ("expert", "non_expert"):
            raise ConfigError(f"unknown mode {self.mode!r}: choose --mode=expert or --mode=non_expert")
        if self.num_episodes < 1:
            raise ConfigError(f"num_episodes={self.num_episodes}: record at least 1 episode (--num_episodes)")

    @property
    def keeps_failures(self) -> bool:
        # The paper's demos are successful in every trial; the non-expert ablation keeps everything.
        return self.mode == "non_expert"


def dataset_features(task: str, cameras: list[str], image_size: int) -> dict[str, dict[str, Any]]:
    image = {"dtype": "image", "shape": (image_size, image_size, 3), "names": ["height", "width", "channels"]}
    env_state_names = TASKS[task].environment_state_names
    return {
        **{f"observation.images.{c}": dict(image) for c in cameras},
        "observation.state": {"dtype": "float32", "shape": (10,), "names": STATE_NAMES},
        "observation.environment_state": {
            "dtype": "float32",
            "shape": (len(env_state_names),),
            "names": env_state_names,
        },
        "action": {"dtype": "float32", "shape": (4,), "names": ACTION_NAMES},
        "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
        "next.done": {"dtype": "bool", "shape": (1,), "names": None},
    }


@dataclass
class EpisodeResult:
    seed: int
    success: bool  # is_success at the final step (labels the episode)
    success_any: bool  # is_success at any step
    frames: list[dict[str, Any]]


def run_episode(env: O2OFetchEnv, expert, seed: int, task_description: str) -> EpisodeResult:
    """Roll out one episode with the expert, returning LeRobot frames (numpy, exact dtypes)."""
    obs, info = env.reset(seed=seed)
    expert.reset()
    frames, success_any = [], bool(info["is_success"])
    for t in range(MAX_EPISODE_STEPS):
        state = env.state  # simulator state before the action
        action = np.asarray(expert.act(state), dtype=np.float32)
        next_obs, reward, terminated, truncated, info = env.step(action)
        success_any |= bool(info["is_success"])
        done = terminated or truncated or t == MAX_EPISODE_STEPS - 1
        frames.append(
            {
                **{f"observation.images.{c}": img for c, img in obs["pixels"].items()},
                "observation.state": obs["agent_pos"],
                "observation.environment_state": state.environment_state,
                "action": action,
                "next.reward": np.array([reward], dtype=np.float32),
                "next.done": np.array([done], dtype=bool),
                "task": task_description,
            }
        )
        obs = next_obs
        if done:
            break
    return EpisodeResult(seed, bool(info["is_success"]), success_any, frames)


@contextmanager
def _episode_metadata(dataset: LeRobotDataset, extra: dict[str, Any]) -> Iterator[None]:
    """Add columns to the episode's row in ``meta/episodes``.

    LeRobot's writer builds that row internally; wrapping the metadata's ``save_episode`` for the duration of
    one ``dataset.save_episode()`` is the narrowest hook that does not copy LeRobot code.
    """
    meta = dataset.meta
    original = meta.save_episode

    def save_episode(episode_index, episode_length, episode_tasks, episode_stats, episode_metadata):
        original(episode_index, episode_length, episode_tasks, episode_stats, {**episode_metadata, **extra})

    meta.save_episode = save_episode
    try:
        yield
    finally:
        del meta.save_episode  # back to the class method


def check_destination(root: Path, overwrite: bool) -> None:
    if root.exists() and not overwrite:
        raise OutputExistsError(
            f"dataset folder {root} already exists: pass --overwrite=true to replace it, or choose another "
            "--dataset.root"
        )


def record(spec: RecordingSpec, repo_id: str, root: str | Path, overwrite: bool = False) -> LeRobotDataset:
    """Record ``spec`` into a LeRobot dataset at ``root`` and return it (read mode)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_o2o.experts import make_expert

    root = Path(root)
    check_destination(root, overwrite)
    partial = partial_path(root)
    if partial.exists():  # left over by an interrupted run: never a complete dataset, safe to discard
        shutil.rmtree(partial)
    root.parent.mkdir(parents=True, exist_ok=True)

    start = time.perf_counter()
    env = O2OFetchEnv(
        spec.task,
        cameras=spec.cameras,
        image_size=spec.image_size,
        multisampling=spec.multisampling,
        camera_rig=spec.camera_rig,
    )
    expert = make_expert(spec.task, spec.mode, seed=spec.seed)
    dataset = LeRobotDataset.create(
        repo_id=repo_id,
        fps=RENDER_FPS,
        features=dataset_features(spec.task, spec.cameras, spec.image_size),
        root=partial,
        robot_type="fetch",
        use_videos=False,  # 84-100 px video decode is ~10x slower than PNG on CPU
        video_backend="pyav",  # no videos anyway; skips the torchcodec probe and its traceback
        image_writer_threads=2,
    )
    try:
        kept, attempts = _record_episodes(spec, env, expert, dataset)
    except BaseException:
        # Interrupted (Ctrl-C included) or failed: close LeRobot's writers, then discard the half-written
        # folder. A hard kill skips this, but only ever leaves the hidden ``.partial`` folder behind.
        dataset.finalize()
        env.close()
        shutil.rmtree(partial, ignore_errors=True)
        raise
    dataset.finalize()
    env.close()

    info = {
        "spec": asdict(spec),
        "repo_id": repo_id,
        "episodes": len(kept),
        "frames": sum(len(e.frames) for e in kept),
        "attempts": attempts,
        "success_rate_kept": float(np.mean([e.success for e in kept])),
        # over every episode rolled out, failures the expert dataset dropped included
        "success_rate_all_attempts": float(sum(e.success for e in kept) / attempts),
        "seeds": [e.seed for e in kept],
        "seconds": round(time.perf_counter() - start, 1),
    }
    (partial / RECORDING_INFO).write_text(json.dumps(info, indent=2))
    write_card(partial, dataset, info)
    check_destination(root, overwrite)  # again: something may have appeared there while we recorded
    replace_dir(partial, root)
    log.info("recorded %d episodes (%d frames) into %s", info["episodes"], info["frames"], root)
    return LeRobotDataset(repo_id, root=root, video_backend="pyav")  # no videos; skips torchcodec probing


class RecordingFailed(O2OError, RuntimeError):
    """The expert kept fewer episodes than asked within ``max_attempts`` (nothing is written)."""


def _record_episodes(spec: RecordingSpec, env: O2OFetchEnv, expert, dataset: LeRobotDataset):
    """Roll out episodes until ``spec.num_episodes`` are kept; returns (kept episodes, attempts)."""
    from lerobot_o2o.utils.progress import progress

    description = TASKS[spec.task].description
    max_attempts = spec.max_attempts or 3 * spec.num_episodes + 10
    kept: list[EpisodeResult] = []
    attempts = 0
    with progress(total=spec.num_episodes, desc=f"record {spec.task}/{spec.mode}", unit="ep") as bar:
        while len(kept) < spec.num_episodes:
            if attempts >= max_attempts:
                raise RecordingFailed(
                    f"only {len(kept)}/{spec.num_episodes} successful episodes in {attempts} attempts: "
                    "the expert is failing; check the task or raise --max_attempts"
                )
            episode = run_episode(env, expert, spec.seed + attempts, description)
            attempts += 1
            if not (episode.success or spec.keeps_failures):
                continue
            for frame in episode.frames:
                dataset.add_frame(frame)
            extra = {"success": episode.success, "success_any": episode.success_any, "seed": episode.seed}
            with _episode_metadata(dataset, extra):
                dataset.save_episode()
            kept.append(episode)
            bar.update(1)
            bar.set_postfix(attempts=attempts, success=f"{np.mean([e.success for e in kept]):.0%}")
    return kept, attempts


def write_card(root: Path, dataset: LeRobotDataset, info: dict[str, Any]) -> None:
    """A LeRobot dataset card (``README.md``) that says how the dataset was made."""
    from lerobot.datasets.utils import create_lerobot_dataset_card

    card = create_lerobot_dataset_card(
        tags=["lerobot-o2o", "fetch", info["spec"]["task"], info["spec"]["mode"]],
        dataset_info=dataset.meta.info,
        license="apache-2.0",
        repo_id=info["repo_id"],
        dataset_description=describe(info),
    )
    card.save(str(root / "README.md"))


def describe(info: dict[str, Any]) -> str:
    spec = info["spec"]
    kept = "successful episodes only" if spec["mode"] == "expert" else "every episode, failures included"
    return (
        f"Scripted **{spec['mode'].replace('_', '-')}** demonstrations of gymnasium-robotics "
        f"`{TASKS[spec['task']].gym_name}-v4`, seen through three cameras, recorded with lerobot-o2o "
        f"({kept}).\n\n"
        f"- episodes: {info['episodes']} ({info['frames']} frames at {RENDER_FPS} fps), kept from "
        f"{info['attempts']} attempts; success at the final step {info['success_rate_kept']:.0%} of kept "
        f"episodes, {info['success_rate_all_attempts']:.0%} of all attempts\n"
        f"- cameras: {', '.join(spec['cameras'])} at {spec['image_size']}x{spec['image_size']} "
        f"(MSAA {'on' if spec['multisampling'] else 'off'}), stored as PNG images\n"
        f"- reset seeds: {spec['seed']} + attempt index (kept: {info['seeds']})\n"
        "- reward: the env's sparse reward (0 at the goal, -1 otherwise); `next.done` marks the 50-step "
        "time limit (truncation), never a terminal state\n"
        f"- recorded with: `lerobot-o2o-record --task={spec['task']} --mode={spec['mode']} "
        f"--num_episodes={spec['num_episodes']} --seed={spec['seed']}`\n"
    )
