"""Policy folders saved by an earlier version of this package, brought to the current ``config.json``.

    python -m lerobot_o2o.policies.migrate FOLDER [FOLDER ...]

Before the ``trials`` sub-config (package commit 79deeb1), an O2O-TD3 ``config.json`` held the experimental
switches at its top level and a ``reward_range`` field, now the env's constant. LeRobot cannot decode such a
file. ``O2OTD3Policy.from_pretrained`` upgrades it in memory; for ``lerobot-eval``, whose config parser is
LeRobot's (it says "The fields `actor_recorded_goals`, ... are not valid for O2OTD3Config"), this command
rewrites the folder's ``config.json`` in place. The values are kept, so the policy is the same one; the
weights and processors are untouched.
"""

from __future__ import annotations

import json
import sys
from dataclasses import fields
from pathlib import Path

from lerobot_o2o.errors import ConfigError

FIXED_REWARD_RANGE = [-1.0, 0.0]  # Fetch's sparse reward, which the critics' target clipping assumes


def upgrade_config(raw: dict) -> tuple[dict, list[str]]:
    """``raw`` (a config.json's dict) in the current layout, and what changed (empty: already current)."""
    from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTrials

    moved_to_trials = {f.name for f in fields(O2OTrials)}
    if raw.get("type") != "o2o_td3" or not (moved_to_trials | {"reward_range"}).intersection(raw):
        return raw, []
    raw, changes = dict(raw), []
    if "reward_range" in raw:
        reward_range = [float(r) for r in raw.pop("reward_range")]
        if reward_range != FIXED_REWARD_RANGE:
            raise ConfigError(
                f"this config.json sets reward_range={reward_range}, which O2O-TD3 no longer takes (the reward "
                f"is Fetch's, {FIXED_REWARD_RANGE}): retrain the policy with this version"
            )
        changes.append("reward_range dropped (the env's constant)")
    moved = {k: raw.pop(k) for k in sorted(moved_to_trials.intersection(raw))}
    if moved:
        raw["trials"] = {**moved, **(raw.get("trials") or {})}
        changes.append(f"{', '.join(moved)} moved under trials")
    return raw, changes


def migrate_folder(folder: str | Path) -> list[str]:
    """Rewrite ``folder``/config.json in the current layout (atomically); returns what changed."""
    from lerobot_o2o.utils.io import write_json

    path = Path(folder) / "config.json"
    if not path.is_file():
        raise ConfigError(f"{path} does not exist: give a policy folder (one holding config.json)")
    raw, changes = upgrade_config(json.loads(path.read_text()))
    if changes:
        write_json(path, raw)
    return changes


def upgraded_config(folder: str | Path):
    """The config of a local policy folder saved in an earlier layout, decoded as LeRobot decodes a current
    one; None when ``folder`` is not local or already current."""
    import tempfile

    from lerobot.configs import PreTrainedConfig

    path = Path(folder) / "config.json"
    if not path.is_file():
        return None
    raw, changes = upgrade_config(json.loads(path.read_text()))
    if not changes:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "config.json").write_text(json.dumps(raw))
        return PreTrainedConfig.from_pretrained(tmp)


def main(argv: list[str] | None = None) -> None:
    folders = sys.argv[1:] if argv is None else argv
    if not folders:
        raise SystemExit("usage: python -m lerobot_o2o.policies.migrate FOLDER [FOLDER ...]")
    for folder in folders:
        changes = migrate_folder(folder)
        print(f"{folder}: {'; '.join(changes) if changes else 'already current'}")


if __name__ == "__main__":
    from lerobot_o2o.errors import install_one_line_errors

    install_one_line_errors()
    main()
