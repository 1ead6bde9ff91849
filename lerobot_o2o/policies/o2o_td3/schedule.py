"""The offline → online schedule of O2O-TD3 (PAPER.md): one object; its f(t) weights the actor's BC term,
its g(t) the exploration noise (the two places marked "the O2O change" in ``modeling_o2o_td3.py``).

``t`` counts training steps: gradient updates in the offline phase, then ``N`` + env steps online (whatever
the updates per env step, so the hand-over is a number of env steps). With ``N = offline_steps`` and ``D = transition_steps``:

    bc_weight(t)         = 1 for t <= N,  1 - (t - N) / D for N < t <= N + D,  0 after     (f(t) in the paper)
    exploration_scale(t) = 1 - bc_weight(t): 0 offline, rising to 1 over the same window   (g(t) in the paper)

``bc_weight`` multiplies the behaviour-cloning term of the actor loss; ``exploration_scale`` multiplies the
Gaussian exploration noise added to the actor's action when collecting online. An abrupt TD3+BC → TD3
switch is ``transition_steps=0``.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class O2OSchedule:
    offline_steps: int  # N_off: updates on the demos alone, BC weight 1 and no exploration noise
    transition_steps: int  # D_trans: the linear hand-over window (0 = abrupt switch)

    def __post_init__(self):
        if self.offline_steps < 0 or self.transition_steps < 0:
            raise ValueError(
                f"schedule steps must be >= 0, got offline_steps={self.offline_steps}, "
                f"transition_steps={self.transition_steps}"
            )

    def bc_weight(self, t: int) -> float:
        """f(t): 1 offline, linear to 0 over the transition, then 0 (plain TD3)."""
        if t <= self.offline_steps:
            return 1.0
        if t >= self.offline_steps + self.transition_steps:
            return 0.0
        return 1.0 - (t - self.offline_steps) / self.transition_steps

    def exploration_scale(self, t: int) -> float:
        """g(t): 0 offline, linear to 1 over the same window, then 1."""
        return 1.0 - self.bc_weight(t)

    def phase(self, t: int) -> str:
        if t <= self.offline_steps:
            return "offline"
        return "transition" if t < self.offline_steps + self.transition_steps else "online"
