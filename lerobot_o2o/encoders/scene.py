"""Where the block rests, from a fixed camera's frames alone: a label-free target for encoder pretraining.

Every Fetch episode starts with the robot in the same pose, so the first frames of a fixed camera's episodes
differ only where the block was placed (the goal is drawn by no marker under the ``workspace_unmarked``
rig). Their per-pixel median is the scene without the block; an episode's first frame minus it is the block,
whose centroid is where it rests in the image. It rests there until the gripper reaches it, so every frame
whose pixels around that spot are still the first frame's gets the same label; frames where the gripper
covers or moves the block get none, and so do episodes whose block the arm hides at the start.

Scored against the simulator (a quadratic map from the label's pixels to the table, fitted for the check
only): within 0.2-0.5 cm RMSE on the recorded Push datasets, and no labelled frame's block had moved by 1 cm.
It labels ~5 frames per expert episode (the approach) and ~15 per non-expert one: few, but they are the
frames far from the block, where CURL's features hold it worst (docs/experiments/push-scene-block.md).
"""

from __future__ import annotations

import numpy as np

VISIBLE = 0.25  # an episode's first frame must differ from the empty scene by this much (of [0, 1]) somewhere
UNCHANGED = 0.05  # a frame keeps the label while its pixels around the block differ from the first's by less
MIN_EPISODES = 5  # a median over fewer first frames may keep a block in the "empty" scene


def scene_blocks(view: np.ndarray, episode_index: np.ndarray) -> np.ndarray:
    """``(N, 2)`` float32 per frame: the resting block's centroid (column, row) in ``view``, each divided by
    the image size; NaN rows for frames without a label.

    ``view`` ``(N, 3, H, W)`` uint8: a fixed camera's frames (the ``global`` view), consecutive per episode;
    ``episode_index`` ``(N,)``.
    """
    view = np.asarray(view)
    episode_index = np.asarray(episode_index).reshape(len(view))
    if view.ndim != 4 or view.shape[1] != 3:
        raise ValueError(f"expected frames shaped (N, 3, H, W), found {view.shape}")
    episodes, starts = np.unique(episode_index, return_index=True)  # an episode's first frame is its start
    if len(episodes) < MIN_EPISODES:
        raise ValueError(
            f"the scene without the block is the median of the episodes' first frames: {len(episodes)} "
            f"episodes are too few, use >= {MIN_EPISODES}"
        )
    first = view[starts].astype(np.float32) / 255.0
    empty = np.median(first, axis=0)
    height, width = view.shape[-2:]
    rows, cols = np.mgrid[0:height, 0:width]
    labels = np.full((len(view), 2), np.nan, np.float32)
    for episode, start in zip(episodes, first, strict=True):
        diff = np.abs(start - empty).mean(0)
        if diff.max() < VISIBLE:
            continue  # the block is hidden (behind the arm) at the start
        blob = diff > 0.5 * diff.max()
        mass = diff * blob
        centroid = ((mass * cols).sum() / mass.sum() / width, (mass * rows).sum() / mass.sum() / height)
        r, c = np.flatnonzero(blob.any(1)), np.flatnonzero(blob.any(0))
        window = (slice(max(r[0] - 1, 0), r[-1] + 2), slice(max(c[0] - 1, 0), c[-1] + 2))
        frames = np.flatnonzero(episode_index == episode)
        patch = view[frames, :, window[0], window[1]].astype(np.float32) / 255.0  # only the window is copied
        change = np.abs(patch - start[:, window[0], window[1]]).mean((1, 2, 3))
        labels[frames[change < UNCHANGED]] = centroid
    return labels
