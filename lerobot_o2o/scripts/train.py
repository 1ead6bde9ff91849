"""``lerobot-o2o-train``: O2O-TD3 offline on the demos, the scheduled transition, then online TD3.

Examples::

    lerobot-o2o-train --config_path=configs/paper/tasks/reach_pixels.json
    lerobot-o2o-train --config_path=configs/recipes/reach_state.json --seed=1 --output_dir=outputs/o2o/reach_state_s1
    lerobot-o2o-train --config_path=configs/paper/tasks/reach_pixels.json --resume=true      # continue a killed run

Writes ``eval.csv`` / ``eval.jsonl`` (success and schedule values per evaluation), ``learning_curve.png``,
``train_config.json`` (the full resolved config), ``checkpoint/`` and the final LeRobot policy in ``policy/``.
"""

from __future__ import annotations

from lerobot_o2o.rl.config import TrainConfig
from lerobot_o2o.scripts.cli import run_cli


def run(cfg: TrainConfig):
    from lerobot_o2o.rl.trainer import train

    return train(cfg)


def main(args: list[str] | None = None) -> None:
    import lerobot_policy_o2o  # noqa: F401  (registers the LeRobot configs, as LeRobot's CLIs do)

    run_cli("lerobot-o2o-train", TrainConfig, run, args)


if __name__ == "__main__":
    main()
