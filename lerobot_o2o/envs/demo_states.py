"""Simulator states along recorded demos: the starts of sim-only resets to demo states (Nair et al. 2018).

A demo recorded by ``lerobot-o2o-record`` is reproduced by resetting with its recorded seed and replaying
its actions: MuJoCo is deterministic. The recording rendered every step, and rendering refreshes the
kinematics that the next step's mocap set-up reads (:meth:`O2OFetchEnv.refresh_kinematics`), so the
replay refreshes them too: then it matches the recorded states to the bit on this machine (without it,
PickAndPlace's block strays by up to 2 cm). Each replayed state is checked against the recording, so a
dataset from another simulator, rig or seed fails here instead of starting episodes from wrong states.
"""

from __future__ import annotations

import numpy as np

from lerobot_o2o.envs.fetch import O2OFetchEnv

# max |replayed - recorded| over the state's numbers (metres, metres per step) still counted as the demo's
# state: a replay here is exact; other CPUs may round contacts differently and drift slowly
TOLERANCE = 1e-3


def replay_states(
    env: O2OFetchEnv, seed: int, actions: np.ndarray, recorded: dict[str, np.ndarray]
) -> tuple[list[dict[str, np.ndarray]], float]:
    """Snapshots (:meth:`O2OFetchEnv.snapshot`) of ``env`` at each frame of a recorded episode, reset with
    ``seed`` and stepped with ``actions`` (T, 4), as long as the replay matches ``recorded``
    (``agent_pos`` and/or ``environment_state``, each (T, d)) within :data:`TOLERANCE`; and the largest
    deviation met (no snapshot when the first frame already differs: the seed does not start this episode)."""
    env.reset(seed=seed)
    states, worst = [], 0.0
    for t in range(len(actions)):
        deviation = max(float(np.abs(getattr(env.state, k) - v[t]).max()) for k, v in recorded.items())
        if deviation > TOLERANCE:
            return states, deviation
        worst = max(worst, deviation)
        states.append(env.snapshot())
        if t + 1 < len(actions):
            env.step(actions[t])
            env.refresh_kinematics()  # as the recording's rendering did
    return states, worst
