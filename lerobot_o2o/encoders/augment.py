"""Batched square crops of image tensors ``(..., C, H, W)``: random (CURL's augmentation) and centred (inference).

Both work on any dtype; crop ``uint8`` images *before* converting them to float (4x less memory traffic).
The random crop is one indexing op over a strided view of every possible window (``Tensor.unfold``), so
there is no Python loop over images; measured on 2 CPU cores for 128 x 9x100x100 uint8 -> 84 (all under
load from other processes, so read the ratios): unfold + index 12.6 ms, flat ``gather`` 22 ms, index
arithmetic on four broadcast index tensors 90 ms, a Python loop of slice copies 54 ms.
"""

from __future__ import annotations

import torch


def _check(images: torch.Tensor, size: int) -> tuple[int, int]:
    if images.dim() < 3:
        raise ValueError(f"expected images shaped (..., C, H, W), got shape {tuple(images.shape)}")
    height, width = images.shape[-2:]
    if height < size or width < size:
        raise ValueError(f"cannot crop {size}x{size} out of {height}x{width} images: need H, W >= {size}")
    return height, width


def random_crop(
    images: torch.Tensor,
    size: int,
    generator: torch.Generator | None = None,
    max_shift: int | None = None,
) -> torch.Tensor:
    """An independent uniformly random ``size`` x ``size`` window of each image; returns a new tensor.

    The same window is taken from all channels of one image, so stacked views stay aligned with each other
    (as in CURL/FERM, whose crop is applied to the stacked frame). ``max_shift`` limits the window to at most
    that many pixels from the centred one along each axis (``None``: anywhere, CURL's crop).
    """
    height, width = _check(images, size)
    lead = images.shape[:-3]
    flat = images.reshape(-1, *images.shape[-3:])
    n = flat.shape[0]
    top_lo, top_hi = _window_range(height, size, max_shift)
    left_lo, left_hi = _window_range(width, size, max_shift)
    top = torch.randint(top_lo, top_hi, (n,), generator=generator, device=images.device)
    left = torch.randint(left_lo, left_hi, (n,), generator=generator, device=images.device)
    # (N, C, H-size+1, W-size+1, size, size): a view of every window, nothing copied yet.
    windows = flat.unfold(2, size, 1).unfold(3, size, 1)
    crops = windows[torch.arange(n, device=images.device), :, top, left]  # (N, C, size, size)
    return crops.reshape(*lead, *crops.shape[-3:])


def _window_range(length: int, size: int, max_shift: int | None) -> tuple[int, int]:
    """``[lo, hi)`` of a window's first index: every position, or those within ``max_shift`` of the centre."""
    if max_shift is None:
        return 0, length - size + 1
    if max_shift < 0:
        raise ValueError(f"max_shift={max_shift} must be >= 0 (or None for an unrestricted crop)")
    centre = (length - size) // 2
    return max(0, centre - max_shift), min(length - size, centre + max_shift) + 1


def center_crop(images: torch.Tensor, size: int) -> torch.Tensor:
    """The centred ``size`` x ``size`` window (a view; deterministic). Odd margins put the extra pixel after."""
    height, width = _check(images, size)
    top, left = (height - size) // 2, (width - size) // 2
    return images[..., top : top + size, left : left + size]
