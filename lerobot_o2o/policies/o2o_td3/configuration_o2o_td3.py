"""Configuration of O2O-TD3: TD3+BC offline, a scheduled hand-over, TD3 online (``--policy.type=o2o_td3``).

The method's fields come first; each deviation from the paper names its source, is off (or at the paper's
value) by default and is set by the shipped recipe (``configs/recipes/``). Switches that only experiments use
live apart, in :class:`O2OTrials` (``--policy.trials.<field>``). What each was measured to do is in
``docs/experiments.md``; ``docs/method.md`` lists the deviations.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import PreTrainedConfig
from lerobot.optim.optimizers import AdamConfig

from lerobot_o2o.policies.feature_config import STATE_KEYS, FeaturePolicyConfig
from lerobot_o2o.policies.o2o_td3.schedule import O2OSchedule

__all__ = ["STATE_KEYS", "O2OTD3Config", "O2OTrials"]

OFFLINE_OBJECTIVES = ("td3_bc", "td3", "bc")


@dataclass
class O2OTrials:
    """Experimental switches, kept for the experiments that measured them; the defaults are the method."""

    # False: the BC term covers the whole batch (the paper's E_B) instead of the demo samples alone.
    bc_on_demos_only: bool = True
    # With HER: the actor's loss reads each sample at its recorded goal; hindsight goals train the critics only.
    actor_recorded_goals: bool = False
    # best_of_actors compares the two actions by the critics' min instead of what the actor maximises.
    best_of_actors_pessimistic: bool = False
    # Pixels with finetune_encoder: false stops the critic's gradient into the encoder online.
    finetune_encoder_online: bool = True
    # Pixels with finetune_encoder: stop the encoder's fine-tuning inside the transition only.
    freeze_encoder_in_transition: bool = False
    # The offline phase's alpha (0: the actor clones the demos while the critics learn); None = alpha.
    offline_alpha: float | None = None
    # CQL's regulariser (Kumar et al. 2020) on each critic: weight * (logsumexp_a' Q(s, a') - Q(s, a_data)),
    # over conservative_actions uniform actions and pi(s). 0 = off.
    conservative_weight: float = 0.0
    conservative_actions: int = 4


@PreTrainedConfig.register_subclass("o2o_td3")
@dataclass
class O2OTD3Config(FeaturePolicyConfig):
    """Defaults are PAPER.md's TD3(+BC) values unless a comment says why not. The observation fields and
    those both policies share (discount, n_step, clip_td_target, grad_clip_norm) are in
    ``FeaturePolicyConfig``."""

    # -- networks ----------------------------------------------------------------------------------
    hidden_dims: list[int] = field(default_factory=lambda: [256, 256])  # actor and each critic
    # Deviation (RLPD): LayerNorm in the critics bounds how far Q extrapolates to actions off the data.
    critic_layer_norm: bool = False
    # Deviation (RLPD/REDQ): 2 = TD3's twins; more: targets from a random pair, the actor follows the mean.
    num_critics: int = 2

    # -- TD3 ---------------------------------------------------------------------------------------
    tau: float = 0.005  # target networks' soft-update rate
    policy_noise: float = 0.2  # target-policy smoothing noise std
    noise_clip: float = 0.5  # ... clipped to this
    policy_delay: int = 2  # actor and targets updated every this many critic updates
    exploration_noise: float = 0.1  # std of the Gaussian exploration noise, scaled by exploration_scale(t)
    # Deviation (HER's DDPG on Fetch, random_eps): with probability exploration_scale(t) * this, a uniform
    # action; Gaussian noise alone never takes a good policy out of the success ball. 0 = the paper.
    random_action_prob: float = 0.3
    lr: float = 3e-4  # Adam, actor and critics
    # Deviation (HER's DDPG on Fetch): penalty on the actor's squared action, which a ReLU critic would
    # push to the corners of the action box off the data. 0 = the paper.
    action_l2: float = 0.0

    # -- TD3+BC and the schedule (the paper) ---------------------------------------------------------
    # What the offline phase optimises: "td3_bc" (the paper), "td3" (no BC term ever: the TD3 -> TD3
    # baseline) or "bc" (the actor clones the demos, the critics wait: the BC -> TD3 baseline).
    offline_objective: str = "td3_bc"
    offline_steps: int = 5000  # N_off: TD3+BC updates on the demos
    transition_steps: int = 5000  # D_trans: bc_weight 1 -> 0 and exploration_scale 0 -> 1 over this window
    # TD3+BC's lambda = alpha / mean|Q|. Deviation: 1.5, not 2.5: 2.5 lost more inside the transition.
    alpha: float = 1.5
    # Deviation: mean|Q| in lambda floored at this: 10 sparse-reward demos keep |Q| small for thousands of
    # updates and lambda large, so the actor followed the critic off the data. 0 = the paper.
    q_scale_floor: float = 10.0
    # Deviation (Nair et al. keep BC throughout): bc_weight(t) never falls below this; 0 = the paper.
    bc_weight_floor: float = 0.0

    # -- learning from the demos (demo-driven RL's anchors) ------------------------------------------
    # Deviation (HER, "future" strategy): this fraction of each batch gets a later achieved goal and its
    # reward recomputed; needs the goal as a vector input. 0 = the paper.
    her_ratio: float = 0.0
    # Deviation: online, BC at online samples pulls towards the frozen end-of-offline actor (the anchor),
    # at demo samples towards the demos; it fades with f(t). False = BC towards the demos alone.
    anchor_offline_actor: bool = True
    # Deviation (pixels with finetune_encoder): the anchor reads a frozen copy of the end-of-offline
    # encoder, so its targets do not drift with the encoder the critic keeps training.
    anchor_frozen_encoder: bool = False
    # Deviation (Q-filter, Nair et al. 2018): after the hand-over, clone a demo action only where the
    # critics value it above the actor's. Not before: switched on at the hand-over it dropped the skill.
    bc_q_filter: bool = False
    # Deviation (IBRL, Hu et al. 2023): keep the end-of-offline actor beside the RL actor; online, act and
    # bootstrap with whichever action the critics value more.
    best_of_actors: bool = False
    # Deviation (IBRL's BC actor): best_of_actors' second actor is trained offline by pure BC on the demos
    # beside the TD3+BC actor, instead of being its copy (the shipped recipe).
    separate_bc_actor: bool = False
    # Deviation: act with the RL action only where mean - margin * std over the critics of its advantage
    # over the BC action is positive (TD targets keep the max). 0: IBRL's point estimate.
    best_of_actors_margin: float = 0.0

    trials: O2OTrials = field(default_factory=O2OTrials)  # experimental switches (not the method)

    def __post_init__(self):
        super().__post_init__()
        if self.offline_objective not in OFFLINE_OBJECTIVES:
            raise ValueError(
                f"offline_objective={self.offline_objective!r}: choose one of {list(OFFLINE_OBJECTIVES)}"
            )
        if self.policy_delay < 1:
            raise ValueError(f"policy_delay={self.policy_delay}: use 1 or more")
        if self.num_critics < 2:
            raise ValueError(f"num_critics={self.num_critics}: use 2 (TD3's twin critics) or more")
        if self.trials.offline_alpha is not None and self.trials.offline_alpha < 0:
            raise ValueError(
                f"offline_alpha={self.trials.offline_alpha}: use a weight >= 0, or null for alpha"
            )
        if not 0.0 <= self.bc_weight_floor <= 1.0:
            raise ValueError(f"bc_weight_floor={self.bc_weight_floor}: use a weight in [0, 1]")
        if not 0.0 <= self.her_ratio <= 1.0:
            raise ValueError(f"her_ratio={self.her_ratio}: use a fraction in [0, 1]")
        if self.separate_bc_actor and not self.best_of_actors:
            raise ValueError("separate_bc_actor trains best_of_actors' second actor: set best_of_actors=true")
        if self.best_of_actors_margin < 0:
            raise ValueError(
                f"best_of_actors_margin={self.best_of_actors_margin}: use 0 or more critic spreads"
            )
        if self.best_of_actors_margin and not self.best_of_actors:
            raise ValueError("best_of_actors_margin sets best_of_actors' choice: set best_of_actors=true")
        if self.her_ratio and self.n_step > 1:
            raise ValueError("her_ratio with n_step > 1 is not supported: relabel 1-step transitions")
        O2OSchedule(self.offline_steps, self.transition_steps)  # validates the step counts

    @property
    def schedule(self) -> O2OSchedule:
        return O2OSchedule(self.offline_steps, self.transition_steps)

    def get_optimizer_preset(self) -> AdamConfig:
        # One optimizer for actor and critics: their losses touch disjoint parameters (the actor loss goes
        # through detached critic weights), so one Adam equals TD3's two with the same learning rate.
        return AdamConfig(lr=self.lr, grad_clip_norm=self.grad_clip_norm)
