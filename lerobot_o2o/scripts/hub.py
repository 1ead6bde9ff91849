"""``lerobot-o2o-hub``: push a recorded LeRobot dataset or a trained policy to the Hugging Face Hub, or pull
one back.

Examples::

    lerobot-o2o-hub --kind=policy --action=push --repo_id=me/o2o_reach_state --root=models/reach_state
    lerobot-o2o-hub --kind=policy --action=pull --repo_id=me/o2o_reach_state --root=/tmp/reach_state

    lerobot-o2o-hub --action=push --repo_id=me/reach_expert --root=datasets/reach_expert
    lerobot-o2o-hub --action=push --repo_id=me/reach_expert --root=datasets/reach_expert --branch=release-1
    lerobot-o2o-hub --action=pull --repo_id=me/reach_expert --revision=main --root=/tmp/reach_expert

The Hub is whatever `huggingface_hub` is configured with (`HF_ENDPOINT`, `HF_TOKEN` or `hf auth login`).
Bad input (no dataset in --root, a repo or revision the Hub does not have, a version-like branch name)
stops with one line naming the problem and the fix, exit status 2.
"""

from __future__ import annotations

from dataclasses import dataclass

from lerobot_o2o.errors import ConfigError
from lerobot_o2o.scripts.cli import run_cli

ACTIONS = ("push", "pull")
KINDS = ("dataset", "policy")


@dataclass
class HubConfig:
    action: str = ""  # push: upload the folder in --root; pull: download --repo_id into --root
    kind: str = "dataset"  # dataset (a LeRobot dataset repo) or policy (a model repo: a saved LeRobot policy)
    repo_id: str = ""  # the repo on the Hub, "<namespace>/<name>"
    root: str | None = None  # the local folder (push: required; pull: default the Hub cache)
    # pull: branch, tag or commit id (default: a dataset's LeRobot version tag, v3.0; a policy's main)
    revision: str | None = None
    branch: str | None = None  # push: push to this branch instead of main (created if new)
    tags: list[str] | None = None  # push: tags written on the dataset card (not git tags)
    private: bool | None = None  # push: visibility of a repo this push creates (None: the Hub's default)
    license: str = "apache-2.0"  # push: license written on the dataset card

    def __post_init__(self):
        if self.action not in ACTIONS:
            raise ConfigError(f"--action must be one of {', '.join(ACTIONS)}, got {self.action!r}")
        if self.kind not in KINDS:
            raise ConfigError(f"--kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if not self.repo_id:
            raise ConfigError("--repo_id is required, e.g. --repo_id=me/reach_expert")
        if self.action == "push" and self.root is None:
            example = "datasets/reach_expert" if self.kind == "dataset" else "models/reach_state"
            raise ConfigError(f"push needs the {self.kind} folder: pass --root, e.g. --root={example}")
        if self.action == "push" and self.revision is not None:
            raise ConfigError("--revision is for pull; to push to a branch other than main pass --branch")
        if self.action == "pull" and self.branch is not None:
            raise ConfigError("--branch is for push; to pull a branch pass --revision=<branch>")


def run(cfg: HubConfig) -> None:
    from lerobot_o2o.data.hub import pull_dataset, pull_policy, push_dataset, push_policy

    if cfg.kind == "policy":
        if cfg.action == "push":
            commit = push_policy(cfg.root, cfg.repo_id, branch=cfg.branch, private=cfg.private)
            print(f"pushed {cfg.root} to {cfg.repo_id}@{cfg.branch or 'main'} (commit {commit})")
        else:
            folder = pull_policy(cfg.repo_id, revision=cfg.revision, root=cfg.root)
            print(f"pulled {cfg.repo_id}@{cfg.revision or 'main'} into {folder}")
        return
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
