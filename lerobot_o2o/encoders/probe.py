"""Linear probe: how much of the true simulator state a frozen encoder's features hold.

Ridge regression in closed form from standardised features to each target, with the ridge strength picked
on a validation split *by episode* of the fitting set (frames of one episode are strongly correlated, so a
frame-wise split would reward memorising episodes), then refitted on the whole fitting set. R² on held-out
episodes is reported per target group, variance-weighted over its coordinates
(``1 - sum SSE / sum SST``): a coordinate that barely moves (the block's height in Push) then counts for
little instead of dominating a plain mean of per-coordinate R². A target with no variance in the test set
(the block in Reach, which has none) gets ``None``.

Errors are also reported on subsets of the held-out frames (``splits``): for ``object_from_gripper`` (the block
seen from the gripper) :func:`near_block_split` separates the frames where the gripper is within 10 cm of the
block, where a grasp is decided and a few cm matter (they include the carry, the block in the hand), from the
frames farther away. Compare each subset's RMSE with its own ``spread``: near the block it is ~1-3 cm a coordinate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_o2o.errors import ConfigError

ALPHAS = tuple(10.0 ** np.arange(-3, 5))  # ridge strengths tried (features are standardised, so ~N scale)
TARGETS = (
    "gripper_pos",
    "object_pos",
    "goal_pos",
    "finger_width",
    "goal_from_gripper",
    "object_from_gripper",
)
# Gripper-block distance under which a frame counts as "near the block" (where a grasp is decided).
NEAR_BLOCK_M = 0.10


def probe_targets(state: np.ndarray, environment_state: np.ndarray) -> dict[str, np.ndarray]:
    """The true state of dataset frames: ``observation.state[:, :3]`` gripper xyz, ``[:, 3:5]`` the two finger
    joints (summed: the opening), ``observation.environment_state`` block xyz then goal xyz. ``goal_from_gripper``
    (goal - gripper) is what a Reach policy that is given the gripper's position still needs from pixels; unlike
    the goal, it varies within an episode, so it is estimated from every frame rather than one goal per episode.
    ``object_from_gripper`` (block - gripper) is likewise what a pick policy needs to reach and grasp the block.
    """
    return {
        "gripper_pos": state[:, 0:3],
        "object_pos": environment_state[:, 0:3],
        "goal_pos": environment_state[:, 3:6],
        "finger_width": state[:, 3:5].sum(axis=1, keepdims=True),
        "goal_from_gripper": environment_state[:, 3:6] - state[:, 0:3],
        "object_from_gripper": environment_state[:, 0:3] - state[:, 0:3],
    }


def near_block_split(
    state: np.ndarray, environment_state: np.ndarray, threshold: float = NEAR_BLOCK_M
) -> dict[str, np.ndarray]:
    """Frame masks by the true gripper-block distance: ``near`` (< ``threshold`` m) and ``elsewhere`` (>=)."""
    distance = np.linalg.norm(np.asarray(environment_state)[:, 0:3] - np.asarray(state)[:, 0:3], axis=1)
    return {"near": distance < threshold, "elsewhere": distance >= threshold}


def rmse_of(error: np.ndarray) -> dict[str, float | list[float] | int]:
    """Per-coordinate RMSE, Euclidean RMSE (``sqrt(mean |error|^2)``) and frame count of ``(N, T)`` errors;
    ``None`` errors for an empty subset."""
    if not len(error):
        return {"rmse": None, "rmse_euclidean": None, "frames": 0}
    error = np.asarray(error, np.float64).reshape(len(error), -1)
    return {
        "rmse": np.sqrt((error**2).mean(0)).tolist(),
        "rmse_euclidean": float(np.sqrt((error**2).sum(1).mean())),
        "frames": len(error),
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


def validation_frames(episodes: np.ndarray, val_fraction: float = 0.2, seed: int = 0) -> np.ndarray:
    """A boolean mask of the frames of a random ``val_fraction`` of the episodes (frames of one episode are
    strongly correlated, so the split is by episode)."""
    unique = np.unique(episodes)
    if len(unique) < 2:
        raise ConfigError(
            f"a validation split needs >= 2 episodes in the fitting set, found {len(unique)}: fit the probe on "
            "a dataset of 2 or more episodes (lerobot-o2o-record --num_episodes)"
        )
    n_val = max(1, round(val_fraction * len(unique)))
    return np.isin(episodes, np.random.default_rng(seed).choice(unique, n_val, replace=False))


def select_alpha(
    x: np.ndarray,
    y: np.ndarray,
    episodes: np.ndarray,
    alphas: tuple[float, ...] = ALPHAS,
    val_fraction: float = 0.2,
    seed: int = 0,
) -> tuple[float, dict[float, float | None]]:
    """The alpha with the best validation R² on a random ``val_fraction`` of the episodes."""
    val = validation_frames(episodes, val_fraction, seed)
    scores = {a: r2_score(y[val], RidgeProbe.fit(x[~val], y[~val], a).predict(x[val])) for a in alphas}
    valid = {a: s for a, s in scores.items() if s is not None}
    best = max(valid, key=valid.get) if valid else alphas[len(alphas) // 2]
    return best, scores


def scored(y_test: np.ndarray, y_pred: np.ndarray, split: dict[str, np.ndarray] | None) -> dict:
    """Held-out R², RMSE per coordinate and of the error vector, the targets' spread, and the same on each
    subset of ``split`` (subset name -> boolean mask over the test frames)."""
    error = y_pred - y_test
    result = {
        "r2": r2_score(y_test, y_pred),
        "rmse": np.sqrt((error**2).mean(0)).tolist(),
        "rmse_euclidean": rmse_of(error)["rmse_euclidean"],
        "spread": y_test.std(0).tolist(),
    }
    if split:
        result["split"] = {
            subset: {**rmse_of(error[mask]), "spread": y_test[mask].std(0).tolist() if mask.any() else None}
            for subset, mask in split.items()
        }
    return result


def linear_probe(
    train_features: np.ndarray,
    train_targets: dict[str, np.ndarray],
    train_episodes: np.ndarray,
    test_features: np.ndarray,
    test_targets: dict[str, np.ndarray],
    splits: dict[str, dict[str, np.ndarray]] | None = None,
) -> dict[str, dict[str, float | None]]:
    """Per target: ``{"r2": held-out R² (None: constant target), "train_r2": ..., "alpha": chosen,
    "rmse": held-out RMSE per coordinate, "rmse_euclidean": of the error vector, "spread": the held-out
    targets' std per coordinate}`` (RMSE and spread in the target's unit: metres for positions; the spread is
    the RMSE of predicting the mean). ``splits`` (target -> subset name -> boolean mask over the test frames)
    adds ``"split": {subset: {"rmse", "rmse_euclidean", "frames", "spread"}}`` to those targets."""
    results = {}
    for name, y_train in train_targets.items():
        alpha, _ = select_alpha(train_features, y_train, train_episodes)
        probe = RidgeProbe.fit(train_features, y_train, alpha)
        y_test = np.asarray(test_targets[name], np.float64).reshape(len(test_features), -1)
        results[name] = scored(
            y_test, probe.predict(test_features).reshape(y_test.shape), (splits or {}).get(name)
        )
        results[name] |= {"train_r2": r2_score(y_train, probe.predict(train_features)), "alpha": alpha}
    return results


def mlp_probe(
    train_features: np.ndarray,
    train_targets: dict[str, np.ndarray],
    train_episodes: np.ndarray,
    test_features: np.ndarray,
    test_targets: dict[str, np.ndarray],
    splits: dict[str, dict[str, np.ndarray]] | None = None,
    hidden: int = 256,
    epochs: int = 150,
    seed: int = 0,
) -> dict[str, dict[str, float | None]]:
    """:func:`linear_probe`'s results from a 2-hidden-layer MLP per target (ReLU, Adam), the readout a policy's
    MLP applies to the features: does a non-linear readout find a position a linear one does not? Trained on
    standardised features and targets on 80% of the fitting episodes; the epoch with the best validation loss
    on the other 20% is kept (``"epochs"`` in place of ``"alpha"``; no refit)."""
    import torch

    torch.manual_seed(seed)
    x = np.asarray(train_features, np.float64)
    x_mean, x_scale = x.mean(0), x.std(0) + 1e-8

    def tensor(a: np.ndarray) -> torch.Tensor:
        return torch.as_tensor((np.asarray(a, np.float64) - x_mean) / x_scale, dtype=torch.float32)

    val = validation_frames(train_episodes, seed=seed)
    xt, xv, x_test = tensor(x[~val]), tensor(x[val]), tensor(test_features)
    results = {}
    for name, y_all in train_targets.items():
        y_all = np.asarray(y_all, np.float64).reshape(len(x), -1)
        y_mean, y_scale = y_all.mean(0), y_all.std(0) + 1e-8
        yt = torch.as_tensor((y_all[~val] - y_mean) / y_scale, dtype=torch.float32)
        yv = torch.as_tensor((y_all[val] - y_mean) / y_scale, dtype=torch.float32)
        net = torch.nn.Sequential(
            torch.nn.Linear(x.shape[1], hidden),
            torch.nn.ReLU(),
            torch.nn.Linear(hidden, hidden),
            torch.nn.ReLU(),
            torch.nn.Linear(hidden, y_all.shape[1]),
        )
        optimizer = torch.optim.Adam(net.parameters(), lr=1e-3, weight_decay=1e-4)
        best, best_epoch, best_state = float("inf"), 0, None
        for epoch in range(1, epochs + 1):
            for batch in torch.randperm(len(xt)).split(256):
                loss = torch.nn.functional.mse_loss(net(xt[batch]), yt[batch])
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
            with torch.no_grad():
                val_loss = float(torch.nn.functional.mse_loss(net(xv), yv))
            if val_loss < best:
                best, best_epoch = val_loss, epoch
                best_state = {k: v.clone() for k, v in net.state_dict().items()}
        net.load_state_dict(best_state)

        def predict(features: torch.Tensor) -> np.ndarray:
            with torch.no_grad():
                return net(features).numpy().astype(np.float64) * y_scale + y_mean  # noqa: B023

        y_test = np.asarray(test_targets[name], np.float64).reshape(len(test_features), -1)
        results[name] = scored(y_test, predict(x_test), (splits or {}).get(name))
        results[name] |= {"train_r2": r2_score(y_all, predict(tensor(x))), "epochs": best_epoch}
    return results
