"""Do the three views hold the goal precisely enough for Reach? A supervised upper bound for any encoder.

    python experiments/pixel_goal_bound.py [--updates 600] [--cameras global wrist goal]
        [--fit outputs/datasets/reach_expert_100 outputs/datasets/reach_non_expert_100]
        [--heldout outputs/encoder_probe_h10/heldout/reach_expert outputs/encoder_probe_h10/heldout/reach_non_expert]
        [--out benchmarks/results/pixel_goal_bound.json]

The CURL encoder's architecture (the same PixelEncoder, random 84 px crops as augmentation, fresh weights)
is trained end to end with a linear head to regress, from the images alone, the goal seen from the gripper
(goal - gripper, what a Reach policy given the gripper's position needs) and the goal itself. Fitted on the
``--fit`` datasets (default: 100 expert + 100 non-expert Reach episodes, 200 goals), scored on held-out
episodes (``benchmarks/encoder_probe.py`` records them: 10 + 10 episodes, reset seeds 50000+ / 60000+) with
centre crops (training crops: CURL's, anywhere, or within ``--max_shift`` px of the centre). It reports the held-out RMSE in cm per axis against the spread of the target, beside the
frozen encoders' linear probe (``encoder_probe.py --encoders``): if a supervised CNN reads the offset to a
centimetre or two, the images hold it and a frozen encoder that does not is the bottleneck; if it cannot,
the cameras are. Reach succeeds within 5 cm. Each cameras setting is one cell of ``--out`` (resumable).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn


def load(roots: list[str], cameras: list[str]):
    from encoder_probe import concat

    from lerobot_o2o.encoders.dataset import load_frames

    return concat([load_frames(Path(r), cameras, 100) for r in roots])


def targets(frames) -> np.ndarray:
    """(N, 6): goal - gripper xyz, then goal xyz (metres), as the linear probe defines them."""
    from lerobot_o2o.encoders.probe import probe_targets

    t = probe_targets(frames.state, frames.environment_state)
    return np.concatenate([t["goal_from_gripper"], t["goal_pos"]], axis=1).astype(np.float32)


def _cm(values: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:.1f}" for v in values) + "]"


def _rounded(values: np.ndarray) -> list[float]:
    return [round(float(v), 2) for v in values]


def main() -> None:
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))  # encoder_probe
    from lerobot_o2o.encoders import CurlConfig
    from lerobot_o2o.encoders.augment import center_crop, random_crop
    from lerobot_o2o.encoders.model import PixelEncoder
    from lerobot_o2o.utils.io import write_json

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fit", nargs="*", default=[
        "outputs/datasets/reach_expert_100", "outputs/datasets/reach_non_expert_100"])  # fmt: skip
    parser.add_argument("--heldout", nargs="*", default=[
        "outputs/encoder_probe_h10/heldout/reach_expert",
        "outputs/encoder_probe_h10/heldout/reach_non_expert"])  # fmt: skip
    parser.add_argument("--cameras", nargs="*", default=["global", "wrist", "goal"])
    parser.add_argument("--updates", type=int, default=600)
    parser.add_argument(
        "--max_shift", type=int, default=None, help="random crops within N px of the centre (0: centre only)"
    )
    parser.add_argument("--batch_size", type=int, default=128)
    parser.add_argument(
        "--readout", default="flatten", help="the encoder's readout: flatten | spatial_softmax"
    )
    parser.add_argument(
        "--frozen_trunk",
        default=None,
        help="freeze the conv trunk: 'random' (its fresh init) or an encoder folder whose convs to load; "
        "only the readout and the head learn (what fine-tuning the readout through the critic could reach)",
    )
    parser.add_argument(
        "--frozen_layers", type=int, default=None, help="with --frozen_trunk: freeze only the first N convs"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="benchmarks/results/pixel_goal_bound.json")
    parser.add_argument("--force", action="store_true")
    args = parser.parse_args()
    out, key = Path(args.out), "+".join(args.cameras)
    if args.max_shift is not None:
        key += f"/max_shift{args.max_shift}"
    if args.readout != "flatten":
        key += f"/{args.readout}"
    if args.frozen_trunk is not None:
        key += f"/frozen_trunk={Path(args.frozen_trunk).name}"
        if args.frozen_layers is not None:
            key += f"/frozen_layers={args.frozen_layers}"
    results = json.loads(out.read_text()) if out.is_file() else {}
    if key in results and not args.force:
        print(json.dumps(results[key], indent=2))
        return

    torch.manual_seed(args.seed)
    fit, test = load(args.fit, args.cameras), load(args.heldout, args.cameras)
    x_fit, x_test = fit.stacked(args.cameras), test.stacked(args.cameras)
    y_fit, y_test = torch.from_numpy(targets(fit)), torch.from_numpy(targets(test))
    mean, std = y_fit.mean(0), y_fit.std(0)
    config = CurlConfig(cameras=args.cameras, readout=args.readout)
    encoder = PixelEncoder(config)
    if args.frozen_trunk is not None:
        if args.frozen_trunk != "random":
            from lerobot_o2o.encoders.checkpoint import load_encoder

            loaded, loaded_config = load_encoder(args.frozen_trunk)
            if loaded_config.cameras != args.cameras:
                raise SystemExit(
                    f"{args.frozen_trunk} reads cameras {loaded_config.cameras}, not {args.cameras}"
                )
            encoder.convs.load_state_dict(loaded.convs.state_dict())
        encoder.convs[: args.frozen_layers].requires_grad_(False)
    model = nn.Sequential(encoder, nn.Linear(config.feature_dim, 6))
    optimizer = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=config.lr)
    generator = torch.Generator().manual_seed(args.seed)

    def held_out_rmse_cm() -> np.ndarray:
        model.eval()
        with torch.no_grad():
            pred = torch.cat(
                [model(center_crop(x_test[i : i + 256], 84)) for i in range(0, len(x_test), 256)]
            )
        model.train()
        return (((pred * std + mean) - y_test) ** 2).mean(0).sqrt().numpy() * 100

    history, start = [], time.perf_counter()
    from tqdm import tqdm

    for update in tqdm(range(1, args.updates + 1), desc=f"supervised {key}", unit="upd"):
        index = torch.randint(len(x_fit), (args.batch_size,), generator=generator)
        crops = random_crop(x_fit[index], 84, generator, args.max_shift)
        loss = F.mse_loss(model(crops), (y_fit[index] - mean) / std)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        if update % 100 == 0 or update == args.updates:
            rmse = held_out_rmse_cm()
            history.append({"update": update, "train_loss": loss.item(), "heldout_rmse_cm": _rounded(rmse)})
            tqdm.write(f"update {update}: loss {loss.item():.3f}, held-out RMSE cm {_cm(rmse)}")
    rmse = held_out_rmse_cm()
    spread = y_test.std(0).numpy() * 100
    results = json.loads(out.read_text()) if out.is_file() else {}  # again: another cell may have finished
    results[key] = {
        "cameras": args.cameras,
        "fit": args.fit,
        "fit_frames": len(x_fit),
        "heldout": args.heldout,
        "heldout_frames": len(x_test),
        "updates": args.updates,
        "max_shift": args.max_shift,
        "readout": args.readout,
        "frozen_trunk": args.frozen_trunk,
        "frozen_layers": args.frozen_layers,
        "seed": args.seed,
        "seconds": round(time.perf_counter() - start, 1),
        "targets": ["goal-gripper x", "goal-gripper y", "goal-gripper z", "goal x", "goal y", "goal z"],
        "heldout_rmse_cm": _rounded(rmse),
        "heldout_std_cm": _rounded(spread),
        "history": history,
    }
    write_json(out, results)
    print(f"{key}: held-out RMSE (cm) {_cm(rmse)} vs spread {_cm(spread)} -> {out}")


if __name__ == "__main__":
    main()
