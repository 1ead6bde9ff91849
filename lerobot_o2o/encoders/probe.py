"""Linear probe: how much of the true simulator state a frozen encoder's features hold.

Ridge regression in closed form from standardised features to each target, with the ridge strength picked
on a validation split *by episode* of the fitting set (frames of one episode are strongly correlated, so a
frame-wise split would reward memorising episodes), then refitted on the whole fitting set. R² on held-out
episodes is reported per target group, variance-weighted over its coordinates
(``1 - sum SSE / sum SST``): a coordinate that barely moves (the block's height in Push) then counts for
little instead of dominating a plain mean of per-coordinate R². A target with no variance in the test set
(the block in Reach, which has none) gets ``None``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_o2o.errors import ConfigError

ALPHAS = tuple(10.0 ** np.arange(-3, 5))  # ridge strengths tried (features are standardised, so ~N scale)
TARGETS = ("gripper_pos", "object_pos", "goal_pos", "finger_width", "goal_from_gripper")


def probe_targets(state: np.ndarray, environment_state: np.ndarray) -> dict[str, np.ndarray]:
    """The true state of dataset frames: ``observation.state[:, :3]`` gripper xyz, ``[:, 3:5]`` the two finger
    joints (summed: the opening), ``observation.environment_state`` block xyz then goal xyz. ``goal_from_gripper``
    (goal - gripper) is what a Reach policy that is given the gripper's position still needs from pixels; unlike
    the goal, it varies within an episode, so it is estimated from every frame rather than one goal per episode.
    """
    return {
        "gripper_pos": state[:, 0:3],
        "object_pos": environment_state[:, 0:3],
        "goal_pos": environment_state[:, 3:6],
        "finger_width": state[:, 3:5].sum(axis=1, keepdims=True),
        "goal_from_gripper": environment_state[:, 3:6] - state[:, 0:3],
    }


@dataclass
class RidgeProbe:
    x_mean: np.ndarray
    x_scale: np.ndarray
    y_mean: np.ndarray
    coef: np.ndarray  # (D, T)
    alpha: float

    @classmethod
    def fit(cls, x: np.ndarray, y: np.ndarray, alpha: float) -> RidgeProbe:
        x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
        x_mean, x_scale = x.mean(0), x.std(0) + 1e-8
        y_mean = y.mean(0)
        xs = (x - x_mean) / x_scale
        # (X^T X + alpha I) coef = X^T y; the intercept is the centring (not penalised).
        gram = xs.T @ xs + alpha * np.eye(xs.shape[1])
        coef = np.linalg.solve(gram, xs.T @ (y - y_mean))
        return cls(x_mean, x_scale, y_mean, coef, float(alpha))

    def predict(self, x: np.ndarray) -> np.ndarray:
        return ((np.asarray(x, np.float64) - self.x_mean) / self.x_scale) @ self.coef + self.y_mean


def r2_score(y: np.ndarray, y_pred: np.ndarray, min_variance: float = 1e-10) -> float | None:
    """Variance-weighted R² over the columns; None when the targets do not vary."""
    y, y_pred = (
        np.asarray(y, np.float64).reshape(len(y), -1),
        np.asarray(y_pred, np.float64).reshape(len(y), -1),
    )
    sst = ((y - y.mean(0)) ** 2).sum()
    if sst <= min_variance * len(y):
        return None
    return float(1.0 - ((y - y_pred) ** 2).sum() / sst)


def select_alpha(
    x: np.ndarray,
    y: np.ndarray,
    episodes: np.ndarray,
    alphas: tuple[float, ...] = ALPHAS,
    val_fraction: float = 0.2,
    seed: int = 0,
) -> tuple[float, dict[float, float | None]]:
    """The alpha with the best validation R² on a random ``val_fraction`` of the episodes."""
    unique = np.unique(episodes)
    rng = np.random.default_rng(seed)
    n_val = max(1, round(val_fraction * len(unique)))
    if len(unique) < 2:
        raise ConfigError(
            f"alpha selection needs >= 2 episodes in the fitting set, found {len(unique)}: fit the probe on a "
            "dataset of 2 or more episodes (lerobot-o2o-record --num_episodes)"
        )
    val = np.isin(episodes, rng.choice(unique, n_val, replace=False))
    scores = {a: r2_score(y[val], RidgeProbe.fit(x[~val], y[~val], a).predict(x[val])) for a in alphas}
    valid = {a: s for a, s in scores.items() if s is not None}
    best = max(valid, key=valid.get) if valid else alphas[len(alphas) // 2]
    return best, scores


def linear_probe(
    train_features: np.ndarray,
    train_targets: dict[str, np.ndarray],
    train_episodes: np.ndarray,
    test_features: np.ndarray,
    test_targets: dict[str, np.ndarray],
) -> dict[str, dict[str, float | None]]:
    """Per target: ``{"r2": held-out R² (None: constant target), "train_r2": ..., "alpha": chosen,
    "rmse": held-out RMSE per coordinate, "spread": the held-out targets' std per coordinate}`` (RMSE and
    spread in the target's unit: metres for positions; the spread is the RMSE of predicting the mean)."""
    results = {}
    for name, y_train in train_targets.items():
        alpha, _ = select_alpha(train_features, y_train, train_episodes)
        probe = RidgeProbe.fit(train_features, y_train, alpha)
        y_test = np.asarray(test_targets[name], np.float64).reshape(len(test_features), -1)
        y_pred = probe.predict(test_features).reshape(y_test.shape)
        error = y_pred - y_test
        results[name] = {
            "r2": r2_score(y_test, y_pred),
            "train_r2": r2_score(y_train, probe.predict(train_features)),
            "alpha": alpha,
            "rmse": np.sqrt((error**2).mean(0)).tolist(),
            "spread": y_test.std(0).tolist(),
        }
    return results
