"""Helpers the trainer tests share: a small Reach run from true state (20 offline updates, 60 env steps),
and a run killed at a given update."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REACH = ROOT / "datasets" / "reach_expert"


def small_config(out: Path, **overrides):
    """A TrainConfig of the shipped Reach demos cut to seconds: 20 offline updates, a 40-step transition,
    60 online env steps, an evaluation of 2 episodes every 30 and a checkpoint at each."""
    from lerobot_o2o.rl.trainer import DatasetConfig, EvalConfig, TrainConfig

    cfg = TrainConfig(
        task="reach",
        dataset=DatasetConfig(root=str(REACH)),
        online_steps=60,
        batch_size=32,
        eval=EvalConfig(every=30, episodes=2),
        checkpoint_every=30,
        output_dir=str(out),
        **overrides,
    )
    cfg.policy.offline_steps = 20
    cfg.policy.transition_steps = 40
    cfg.policy.device = "cpu"
    return cfg


def train_killed_at_update(cfg, monkeypatch, update: int) -> None:
    """``train(cfg)`` until its ``update``-th call of ``Trainer.update`` raises KeyboardInterrupt, as a kill
    would (what was checkpointed by then stays); ``Trainer.update`` is the real one again afterwards."""
    import pytest

    from lerobot_o2o.rl import trainer as trainer_module

    real_update, calls = trainer_module.Trainer.update, {"n": 0}

    def dying_update(self, t):
        calls["n"] += 1
        if calls["n"] == update:
            raise KeyboardInterrupt
        return real_update(self, t)

    with monkeypatch.context() as patch:
        patch.setattr(trainer_module.Trainer, "update", dying_update)
        with pytest.raises(KeyboardInterrupt):
            trainer_module.train(cfg)
