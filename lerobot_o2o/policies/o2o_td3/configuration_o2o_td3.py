"""Configuration of O2O-TD3: TD3+BC offline, a scheduled hand-over, TD3 online (``--policy.type=o2o_td3``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import PreTrainedConfig
from lerobot.optim.optimizers import AdamConfig

from lerobot_o2o.policies.feature_policy import STATE_KEYS, FeaturePolicyConfig
from lerobot_o2o.policies.o2o_td3.schedule import O2OSchedule

__all__ = ["STATE_KEYS", "O2OTD3Config"]

OFFLINE_OBJECTIVES = ("td3_bc", "td3", "bc")


@PreTrainedConfig.register_subclass("o2o_td3")
@dataclass
class O2OTD3Config(FeaturePolicyConfig):
    """Defaults are PAPER.md's TD3(+BC) values unless a comment says why not. The observation fields
    (encoder_path, finetune_encoder, use_agent_pos, ...) are in ``FeaturePolicyConfig``."""

    # -- networks ----------------------------------------------------------------------------------
    hidden_dims: list[int] = field(default_factory=lambda: [256, 256])  # actor and each critic
    # Deviation (RLPD, Ball et al. 2023): LayerNorm after each hidden layer of the critics bounds how far
    # Q extrapolates to actions the data never shows, which is what the actor follows once BC fades.
    critic_layer_norm: bool = False
    # Deviation (RLPD/REDQ): critics in the ensemble, one batched module. 2 = TD3's twin critics (the
    # target is their min, the actor follows Q1); more: the target is the min of a random pair, the actor
    # follows the ensemble's mean, which averages out single critics' extrapolation errors.
    num_critics: int = 2

    # -- TD3 ---------------------------------------------------------------------------------------
    discount: float = 0.99  # gamma
    # Deviation (DDPGfD, Vecerik et al. 2017): n-step TD targets in lerobot-o2o-train (lerobot-train's
    # offline steps stay 1-step: its loader gives (o_t, o_t+1) pairs). 1 = the paper.
    n_step: int = 1
    tau: float = 0.005  # target networks' soft-update rate
    policy_noise: float = 0.2  # target-policy smoothing noise std
    noise_clip: float = 0.5  # ... clipped to this
    policy_delay: int = 2  # actor and targets updated every this many critic updates
    exploration_noise: float = 0.1  # std of the Gaussian exploration noise, scaled by exploration_scale(t)
    # Deviation (HER's DDPG on these Fetch tasks, Plappert et al. 2018, random_eps=0.3): with probability
    # exploration_scale(t) * random_action_prob the behaviour action is uniform in [-1, 1] instead. The
    # Gaussian noise alone never takes a good Reach policy out of the 5-cm success ball, so the critic
    # never learns that leaving it costs, and its action-gradient there is extrapolation. 0 = the paper.
    random_action_prob: float = 0.3
    lr: float = 3e-4  # Adam, actor and critics
    grad_clip_norm: float = 10.0  # global gradient-norm clip (LeRobot's Adam preset default)

    # -- learning from the demos (anchors of demo-driven RL) -------------------------------------------
    # Deviation (HER, Andrychowicz et al. 2017; "future" strategy): this fraction of every batch, demo and
    # online transitions alike, has its goal replaced by the achieved goal of a later step of the same
    # episode and its reward recomputed with the env's compute_reward. Sparse rewards then carry signal
    # from the first episode. Needs the goal as a vector input (the state mode). 0 = the paper.
    her_ratio: float = 0.0
    # Deviation (Q-filter, Nair et al. 2018): once the hand-over is over (f(t) = 0, the BC term then at
    # bc_weight_floor), the demo BC term counts only where the critics value the demo's action above the
    # actor's own, so the demos cannot hold the actor back where it has learned better. Not before: offline
    # the critics have seen the demos' actions alone, and switched on at the hand-over the filter dropped
    # most of the BC term at once and the policy with it (PickAndPlace 55% -> 30% in 500 steps, 50% without
    # it; docs/experiments.md). False = the paper's BC term everywhere.
    bc_q_filter: bool = False
    # Experimental (benchmarks/offline_phase.py): with her_ratio > 0, hindsight goals train the critics only;
    # the actor's loss (Q, BC, anchor, action penalty) reads each sample with the goal it was recorded for.
    # Cloning the demos under hindsight goals cost pure BC 7 points on PickAndPlace; the recipe's offline phase
    # ended at 47/44/51% with this, 45/41/42% without (3 seeds x 100 episodes), but online (seed 0) the
    # policy first reached 90% at 27k instead of 7k: hindsight goals matter to the actor online.
    # False: the actor learns on the relabelled batch too (HER's way).
    actor_recorded_goals: bool = False
    # Deviation (Nair et al. 2018 keep BC throughout): bc_weight(t) never falls below this, so online the
    # schedule hands over from 1 to this floor instead of 0 (exploration_scale still rises 0 -> 1). With
    # bc_q_filter the remaining BC term acts only where the demos are still better. 0 = the paper.
    bc_weight_floor: float = 0.0
    # Deviation (IBRL, Hu et al. 2023): keep the end-of-offline actor (frozen) beside the learning actor;
    # online, act and bootstrap TD targets with whichever of the two actions the critics value more. The
    # offline skill then acts wherever it is better until the RL actor surpasses it. False = the paper.
    best_of_actors: bool = False
    # Deviation (IBRL trains its BC actor by imitation alone): the end-of-offline actor that best_of_actors
    # and anchor_offline_actor keep is trained offline as pure BC on the demos at their recorded goals (the
    # pure-BC reference's objective and update count), beside the TD3+BC actor, instead of being that
    # actor's copy; the policy acts with the better of the two from the end of offline on. False: the copy
    # (its end of offline was below pure BC on every seed of Push and PickAndPlace). The shipped recipe: true.
    separate_bc_actor: bool = False
    # Experimental: best_of_actors compares the two actions by the min over the critics instead of what the
    # actor maximises (Q1 of TD3's twins): the RL actor climbs Q1's errors, the other critic checks them.
    best_of_actors_pessimistic: bool = False
    # Deviation (the shipped recipe: 1): when acting, take the RL action only where the critics' lower
    # bound on its advantage over the BC action is positive: mean - margin * std over the critics of
    # Q(s, a_RL) - Q(s, a_BC). With 10 demos the offline critics disagree most where the RL action leaves the demos, so the
    # BC action keeps acting there (IBRL itself compares point estimates). TD targets keep the max. With
    # separate_bc_actor and 1 (3 seeds): end of offline Push 11/14/13% on 300 episodes (pure BC 11/11/14),
    # PickAndPlace 48/54/50% on 100 (pure BC 53/48/48); online no hand-over evaluation more than 10 points
    # below it (docs/experiments.md). 0: the point estimate (what the actor maximises).
    best_of_actors_margin: float = 0.0

    # -- TD3+BC and the schedule ---------------------------------------------------------------------
    # TD3+BC: lambda = alpha / mean|Q|. Deviation: 1.5, not TD3+BC's 2.5. On Reach (state, with the anchor and
    # random actions, evaluated every 500 steps) alpha 2.5 lost 10-20 points inside the transition on all 3
    # seeds, 1.5 lost 5, 5 and 25, 1.0 lost 5 and 5 but dipped deepest at f = 0 (docs/experiments.md, handover_sweep/).
    alpha: float = 1.5
    # Experimental (benchmarks/offline_phase.py): the offline phase's alpha; None = alpha throughout (the
    # paper). 0 clones the demos offline while the critics learn their values; the Q term starts at the
    # hand-over. With actor_recorded_goals the offline actor's objective is then pure BC's (PickAndPlace, 3
    # seeds x 100 episodes: 38/51/47%, pure BC 53/48/48%, the recipe 45/41/42%).
    offline_alpha: float | None = None
    # Deviation (measured: benchmarks/offline_phase.py, docs/experiments.md): a floor on mean|Q| in lambda. With 10
    # sparse-reward demos the critic's |Q| stays ~0.3-2 for thousands of updates, lambda = 2.5 / mean|Q|
    # becomes large and the actor follows the critic's extrapolation off the data: the paper's TD3+BC ended
    # the offline phase at 0% on Reach where pure BC reached 15-35%. Floored at 10 (lambda <= 0.25) it
    # kept 35-40%. Once |Q| grows past the floor online, lambda is the paper's. 0 disables the floor.
    q_scale_floor: float = 10.0
    # Deviation: clip TD targets to the range the rewards allow, [r_min, r_max] / (1 - gamma). Sparse
    # rewards in {-1, 0} put every true Q in [-1/(1-gamma), 0]; without the clip Q was seen going positive.
    clip_td_target: bool = True
    # Deviation: the BC term pulls towards the *demonstrations'* actions only. Over the whole buffer
    # (the paper's E_B), once online data outnumbers the 490 demo transitions the BC term mostly pulls the
    # actor towards its own past actions, and the hand-over lost the offline skill (docs/experiments.md).
    bc_on_demos_only: bool = True
    # Deviation (measured: experiments/handover_probe.py): online, the BC term also covers the batch's online
    # transitions, with the *end-of-offline actor's* action (kept frozen) as the target; demo transitions
    # keep the demo action. With BC on the demos alone, 250 online updates moved the actor by ~2.5 (of a
    # max 4) at the new goals' states while it stayed within 0.15 at the demos' states: the critic's
    # action-gradient off the demos rules there, and final success fell 95% -> 5%. The anchor fades with
    # bc_weight(t) like the BC term itself. False = the paper's BC target (with bc_on_demos_only: demos only).
    anchor_offline_actor: bool = True
    # Deviation (pixels with finetune_encoder only; experimental, experiments/anchor_drift.py): the anchor reads a
    # frozen copy of the end-of-offline encoder (centre crop). Otherwise its input is the encoder the critic
    # keeps training online, so its frozen weights meet features they were never trained on and its BC
    # targets drift with the encoder. With best_of_actors the anchor is also IBRL's second actor, and it
    # reads the frozen copy when acting and in TD targets too. False = the anchor reads the current encoder.
    anchor_frozen_encoder: bool = False
    # Experimental (pixels with finetune_encoder only): false stops the critic's gradient into the encoder in
    # lerobot-o2o-train's online updates, so actor and critics read the end-of-offline encoder from then on.
    # It separates the encoder's online drift from the critic's takeover at the hand-over. True = fine-tune
    # throughout (FERM's way).
    finetune_encoder_online: bool = True
    # Experimental (pixels with finetune_encoder; benchmarks/results/reach/handover_pixels/): the critic's
    # gradient stops at the encoder inside the transition (0 < t - N_off < D_trans) and fine-tuning resumes once
    # bc_weight is 0. The actor is cloned on features the critic keeps reshaping: with fine-tuning throughout,
    # success fell 20% -> 0% by f = 0.6 with the BC term intact; frozen, it held 20-25% down to f = 0.125 (and
    # with alpha 0.01, no q_scale_floor, to f = 0), though plain TD3 lost it after f = 0 all the same.
    # False = fine-tune throughout (FERM's way).
    freeze_encoder_in_transition: bool = False
    # Deviation (HER's DDPG on these Fetch tasks, Plappert et al. 2018): penalty on the actor's squared
    # action. A ReLU critic is piecewise linear in the action, so off the data its maximum sits at a corner
    # of the action box; the penalty keeps the actor from running there. 0 = the paper.
    action_l2: float = 0.0
    # Experimental deviation (CQL's regulariser, Kumar et al. 2020; Cal-QL applies it offline-to-online): adds
    # weight * mean_s[logsumexp_a' Q(s, a') - Q(s, a_data)] to each critic's loss, a' = conservative_actions
    # uniform actions and pi(s). Sparse {-1, 0} rewards make a critic trained on mostly successful data output
    # ~0 -- the best possible value -- wherever it has no data, so the actor heads there once BC fades.
    # 0 = the paper.
    conservative_weight: float = 0.0
    conservative_actions: int = 4
    reward_range: tuple[float, float] = (-1.0, 0.0)  # the env's sparse reward (0 at the goal, -1 otherwise)
    # What the offline phase optimises: "td3_bc" (the paper), "td3" (no BC term at any time: the TD3 -> TD3
    # baseline) or "bc" (the actor clones the demos, the critics stay untrained until the online phase:
    # the BC -> TD3 baseline).
    offline_objective: str = "td3_bc"
    offline_steps: int = 5000  # N_off: TD3+BC updates on the demos
    transition_steps: int = 5000  # D_trans: bc_weight 1 -> 0 and exploration_scale 0 -> 1 over this window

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
        if self.offline_alpha is not None and self.offline_alpha < 0:
            raise ValueError(f"offline_alpha={self.offline_alpha}: use a weight >= 0, or null for alpha")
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
