"""``lerobot-o2o-hub``: push a recorded LeRobot dataset to the Hugging Face Hub, or pull one back.

Examples::

    lerobot-o2o-hub --action=push --repo_id=me/reach_expert --root=datasets/reach_expert
    lerobot-o2o-hub --action=push --repo_id=me/reach_expert --root=datasets/reach_expert --branch=release-1
    lerobot-o2o-hub --action=pull --repo_id=me/reach_expert --revision=main --root=/tmp/reach_expert

The Hub is whatever `huggingface_hub` is configured with (`HF_ENDPOINT`, `HF_TOKEN` or `hf auth login`).
Bad input (no dataset in --root, a repo or revision the Hub does not have, a version-like branch name)
stops with one line naming the problem and the fix, exit status 2.
"""

from __future__ import annotations

from dataclasses import dataclass

from lerobot_o2o.scripts.cli import run_cli

ACTIONS = ("push", "pull")


@dataclass
class HubConfig:
    action: str = ""  # push: upload the dataset in --root; pull: download --repo_id into --root
    repo_id: str = ""  # the dataset repo on the Hub, "<namespace>/<name>"
    root: str | None = None  # the local dataset folder (push: required; pull: default LeRobot's Hub cache)
    revision: str | None = None  # pull: branch, tag or commit id (default: LeRobot's version tag, v3.0)
    branch: str | None = None  # push: push to this branch instead of main (created if new)
    tags: list[str] | None = None  # push: tags written on the dataset card (not git tags)
    private: bool | None = None  # push: visibility of a repo this push creates (None: the Hub's default)
    license: str = "apache-2.0"  # push: license written on the dataset card

    def __post_init__(self):
        if self.action not in ACTIONS:
            raise ValueError(f"--action must be one of {', '.join(ACTIONS)}, got {self.action!r}")
        if not self.repo_id:
            raise ValueError("--repo_id is required, e.g. --repo_id=me/reach_expert")
        if self.action == "push" and self.root is None:
            raise ValueError("push needs the dataset folder: pass --root, e.g. --root=datasets/reach_expert")
        if self.action == "push" and self.revision is not None:
            raise ValueError("--revision is for pull; to push to a branch other than main pass --branch")
        if self.action == "pull" and self.branch is not None:
            raise ValueError("--branch is for push; to pull a branch pass --revision=<branch>")


def run(cfg: HubConfig) -> None:
    from lerobot_o2o.data.hub import pull_dataset, push_dataset

    if cfg.action == "push":
        commit = push_dataset(
            cfg.root, cfg.repo_id, branch=cfg.branch, tags=cfg.tags, private=cfg.private, license=cfg.license
        )
        print(f"pushed {cfg.root} to {cfg.repo_id}@{cfg.branch or 'main'} (commit {commit})")
    else:
        dataset = pull_dataset(cfg.repo_id, revision=cfg.revision, root=cfg.root, video_backend="pyav")
        print(
            f"pulled {cfg.repo_id}@{dataset.revision} into {dataset.root} "
            f"({dataset.num_episodes} episodes, {dataset.num_frames} frames)"
        )


def main(args: list[str] | None = None) -> None:
    run_cli("lerobot-o2o-hub", HubConfig, run, args)


if __name__ == "__main__":
    main()
