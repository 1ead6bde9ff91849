"""Configuration of the FERM baseline: SAC on the frozen CURL features (``--policy.type=ferm_sac``).

FERM (Zhan et al. 2020) = demos in the replay buffer + CURL-pretrained encoder + SAC with random-crop
augmentation. Defaults are the CURL/FERM SAC values (hidden 1024, lr 1e-3, temperature 0.1 with its own
lr 1e-4 and beta 0.5, critic tau 0.01, actor and target updates every 2 critic updates, batch 128).
On CPU the encoder stays frozen and the buffer's stored crops are the augmentation (FERM fine-tunes the CNN
inside SAC: ``finetune_encoder=true`` where a GPU allows it); numbers say which variant they come from.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import PreTrainedConfig
from lerobot.optim.optimizers import AdamConfig

from lerobot_o2o.policies.feature_config import FeaturePolicyConfig


@PreTrainedConfig.register_subclass("ferm_sac")
@dataclass
class FermSACConfig(FeaturePolicyConfig):
    hidden_dims: list[int] = field(default_factory=lambda: [1024, 1024])  # actor and each critic (FERM)
    critic_tau: float = 0.01  # critics' target soft-update rate (CURL-SAC)
    actor_update_freq: int = 2  # actor (and temperature) updated every this many critic updates
    target_update_freq: int = 2  # critic targets soft-updated every this many critic updates
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    init_temperature: float = 0.1  # SAC's alpha at the start
    temperature_lr: float = 1e-4  # Adam lr of log(alpha) ...
    temperature_beta: float = 0.5  # ... and its beta1 (CURL-SAC)
    target_entropy: float | None = None  # None = -|A|
    log_std_min: float = -10.0  # the actor's log std is squashed into [min, max] (CURL-SAC)
    log_std_max: float = 2.0
    # SAC updates on the demos before the first env step. FERM has none (0): its demos only seed the buffer.
    offline_steps: int = 0

    def __post_init__(self):
        super().__post_init__()
        for name in ("actor_update_freq", "target_update_freq"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}={getattr(self, name)}: use 1 or more")
        if self.offline_steps < 0:
            raise ValueError(f"offline_steps={self.offline_steps}: use 0 or more")
        if self.privileged_critic:
            raise ValueError(
                "privileged_critic is an o2o_td3 option: ferm_sac's actor reads all the critic reads"
            )

    def get_optimizer_preset(self) -> AdamConfig:
        # lerobot-train's single optimizer; lerobot-o2o-train builds FERM's per-network groups instead.
        return AdamConfig(lr=self.critic_lr, grad_clip_norm=self.grad_clip_norm)
