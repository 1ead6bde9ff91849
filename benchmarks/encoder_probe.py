"""How much true state do CURL features hold? Linear-probe R² per task x encoder x camera set, plus throughput.

    python benchmarks/encoder_probe.py [--data_dir datasets] [--updates 1600] [--tasks reach push pick_and_place]
        [--work_dir outputs/encoder_probe] [--out benchmarks/results/encoder_probe.json] [--force]
        [--redo_throughput] [--curve reach [--curve_updates 1600 --curve_every 200]]
        [--encoders outputs/encoders/reach_expert outputs/encoders/reach_expert_keypoints ...]
        [--camera_rig workspace_unmarked] [--cameras global wrist]

For each task the probe is fitted on the frames of the task's two datasets (``<data_dir>/<task>_expert`` and
``<task>_non_expert``: the same fitting set for every encoder) and scored on held-out episodes recorded here
with other seeds (expert at seeds 50000+, non-expert at 60000+, ``--heldout_episodes`` each; cached under
``--work_dir/heldout``). Encoders: CURL pretrained on the expert dataset, on the non-expert dataset, and the
same network at its random initialisation; each with the three cameras (global, wrist, goal) and without the
goal-aware view (global, wrist: a separate encoder). Targets: gripper xyz, block xyz (none in Reach), goal xyz,
finger opening, goal - gripper, block - gripper; ridge alpha chosen on an episode-wise validation split
(lerobot_o2o.encoders.probe). The block seen from the gripper is also scored apart on the held-out frames where
the gripper is within 10 cm of the block (where a grasp is decided) and elsewhere (``split`` in its probe).

``--encoders`` probes existing encoder folders (any lerobot-o2o-pretrain output, or a saved pixel policy's
folder: the encoder it reads, fine-tuned or not) on the same frames of each
task in ``--tasks``, as cells ``<task>/<--tag>/<folder name>``: the quick check of an encoder variant before
spending RL runs on it (a Reach probe takes about a minute; an RL cell from pixels 15). ``--camera_rig`` and
``--cameras`` render the held-out episodes with the encoders' rig and cameras (cameras default to the union of
the encoders'; with ``--camera_rig``, an encoder or fitting dataset of another rig is refused, since its frames
show other views). ``--encoders`` skips the throughput timing unless ``--redo_throughput``.

Resumable: every finished cell is written to ``--out`` at once and skipped on the next run (``--force`` redoes
them); pretrained encoders are kept under ``--work_dir/encoders`` and reused when their update count matches.
Each cell records the updates it used, its pretraining time and the machine's load average (other jobs
sharing the 2 cores slow pretraining down 2-3x).

``--curve <task>`` also runs one default pretraining (three cameras, expert data, ``--curve_updates``) and
probes it every ``--curve_every`` updates: held-out R² against updates, and the measured time of that run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import torch

import lerobot_o2o
from lerobot_o2o.encoders import CurlConfig, CurlModel, FrozenEncoder
from lerobot_o2o.encoders.augment import center_crop, random_crop
from lerobot_o2o.encoders.dataset import Frames, load_frames
from lerobot_o2o.encoders.pretrain import METRICS_NAME, pretrain, write_output
from lerobot_o2o.encoders.probe import TARGETS, linear_probe, mlp_probe, near_block_split, probe_targets
from lerobot_o2o.envs import CAMERA_NAMES
from lerobot_o2o.envs.cameras import DEFAULT_RIG, RIGS
from lerobot_o2o.errors import ConfigError
from lerobot_o2o.utils.io import write_json
from lerobot_o2o.utils.provenance import provenance

CAMERA_SETS = {"gsi": ["global", "wrist", "goal"], "no_goal": ["global", "wrist"]}
ENCODERS = ("expert", "non_expert", "random")
HELDOUT_SEEDS = {"expert": 50000, "non_expert": 60000}


def heldout_root(
    work_dir: Path,
    task: str,
    mode: str,
    episodes: int,
    image_size: int = 100,
    cameras: list[str] | None = None,
    camera_rig: str | None = None,
) -> Path:
    """The held-out episodes of ``task``/``mode`` (recorded here on first use; the folder name carries the size,
    and the rig and cameras when given and not the defaults, so each rendering has its own cache)."""
    from lerobot_o2o.data.record import RecordingSpec, record

    cameras = list(CAMERA_NAMES) if cameras is None else list(cameras)
    name = f"{task}_{mode}" + ("" if image_size == 100 else f"_{image_size}")
    name += "" if camera_rig in (None, DEFAULT_RIG) else f"_{camera_rig}"
    name += "" if cameras == list(CAMERA_NAMES) else "_" + "+".join(cameras)
    root = work_dir / "heldout" / name
    if not (root / "meta" / "info.json").is_file():
        spec = RecordingSpec(
            task=task,
            mode=mode,
            num_episodes=episodes,
            seed=HELDOUT_SEEDS[mode],
            image_size=image_size,
            cameras=cameras,
            camera_rig=camera_rig or DEFAULT_RIG,
        )
        record(spec, repo_id=f"lerobot_o2o/{task}_{mode}_heldout", root=root, overwrite=root.exists())
    return root


def concat(frames: list[Frames]) -> Frames:
    offset, episodes = 0, []
    for f in frames:  # keep episodes of different datasets distinct for the validation split
        episodes.append(f.episode_index + offset)
        offset = episodes[-1].max() + 1
    return Frames(
        images={c: torch.cat([f.images[c] for f in frames]) for c in frames[0].images},
        episode_index=np.concatenate(episodes),
        state=np.concatenate([f.state for f in frames]),
        environment_state=np.concatenate([f.environment_state for f in frames]),
        source=" + ".join(f.source for f in frames),
    )


def get_encoder(
    task: str, source: str, cameras: list[str], updates: int, data_dir: Path, work_dir: Path, camset: str
) -> tuple[FrozenEncoder, dict]:
    """The encoder of one cell: pretrained (cached by folder) or at its random initialisation."""
    config = CurlConfig(cameras=cameras, updates=updates)
    if source == "random":
        return FrozenEncoder(CurlModel(config).query_encoder.eval(), config), {"updates": 0}
    folder = work_dir / "encoders" / f"{task}_{source}_{camset}"
    metrics_file = folder / METRICS_NAME
    if not (metrics_file.is_file() and json.loads(metrics_file.read_text())["updates"] == updates):
        frames = load_frames(data_dir / f"{task}_{source}", cameras, config.image_size)
        load = os.getloadavg()[0]
        result = pretrain(config, frames.stacked(cameras), log_every=max(1, updates // 8))
        data = {"source": frames.source, "episodes": frames.num_episodes, "frames": len(frames)}
        data["load_average_at_start"] = load
        write_output(result, folder, data=data, overwrite=True)
    metrics = json.loads(metrics_file.read_text())
    info = {
        k: metrics[k] for k in ("updates", "final_loss", "final_accuracy", "seconds", "frames_per_second")
    }
    info["load_average_at_start"] = metrics["data"].get("load_average_at_start")
    info["folder"] = str(folder)
    return FrozenEncoder.from_pretrained(folder), info


def policy_encoder(folder: Path) -> tuple[FrozenEncoder, dict]:
    """The encoder a saved pixel policy reads (``encoder.*`` of its weights: after the critic's fine-tuning
    when the policy fine-tuned it), with the policy's ``encoder_config``. Read from the weights file alone:
    the probe needs the encoder's tensors, not the actor, critics and processors ``from_pretrained`` builds."""
    from safetensors.torch import load_file

    from lerobot_o2o.encoders.model import PixelEncoder

    config = CurlConfig(**json.loads((folder / "config.json").read_text())["encoder_config"])
    prefix = "encoder.encoder."
    tensors = load_file(folder / "model.safetensors")
    network = PixelEncoder(config)
    network.load_state_dict({k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)})
    encoder = FrozenEncoder(network.eval(), config)
    info = {
        "folder": str(folder),
        "updates": config.updates,  # its pretraining's; the policy's updates since then below
        "policy_updates": int(tensors["num_updates"]) if "num_updates" in tensors else None,
        "cameras": list(encoder.cameras),
        "camera_rig": config.camera_rig,
    }
    return encoder, info


def folder_encoder(folder: Path) -> tuple[FrozenEncoder, dict]:
    """An encoder pretrained elsewhere, with what its pretraining wrote about itself (when it did); or, for a
    saved policy's folder, the encoder that policy reads (:func:`policy_encoder`)."""
    if json.loads((folder / "config.json").read_text()).get("encoder_config"):
        return policy_encoder(folder)
    encoder = FrozenEncoder.from_pretrained(folder)
    metrics_file = folder / METRICS_NAME
    metrics = json.loads(metrics_file.read_text()) if metrics_file.is_file() else {}
    info = {
        k: metrics.get(k) for k in ("updates", "final_loss", "final_accuracy", "seconds", "torch_threads")
    }
    data = metrics.get("data", {})
    info.update(
        folder=str(folder),
        cameras=list(encoder.cameras),
        source=data.get("source"),
        episodes=data.get("episodes"),
        frames=data.get("frames"),
        camera_rig=encoder.config.camera_rig,
    )
    return encoder, info


def check_rig(what: str, rig: str | None, camera_rig: str | None) -> None:
    """An encoder or dataset rendered with another rig than the held-out episodes (``camera_rig``; None: not
    checked) sees other views."""
    if camera_rig is not None and rig is not None and rig != camera_rig:
        raise ConfigError(
            f"{what} was rendered with the {rig!r} camera rig, the held-out episodes with {camera_rig!r}: "
            f"pass --camera_rig={rig}"
        )


def features(encoder: FrozenEncoder, frames: Frames) -> np.ndarray:
    return encoder.encode({c: frames.images[c] for c in encoder.cameras}).numpy()


@dataclass
class ProbeData:
    """One task's probe frames: fitting set (its two datasets) and held-out test set (other seeds)."""

    fit: Frames
    test: Frames
    readout: str = "linear"  # linear: ridge (the default); mlp: a 2-hidden-layer MLP per target

    def probe(self, encoder: FrozenEncoder) -> dict:
        return (mlp_probe if self.readout == "mlp" else linear_probe)(
            features(encoder, self.fit),
            probe_targets(self.fit.state, self.fit.environment_state),
            self.fit.episode_index,
            features(encoder, self.test),
            probe_targets(self.test.state, self.test.environment_state),
            splits={"object_from_gripper": near_block_split(self.test.state, self.test.environment_state)},
        )

    def cell(self, encoder: FrozenEncoder, info: dict, start: float) -> dict:
        """One result cell: the encoder's info, its probe, the frame counts and the time since ``start``."""
        return {
            "encoder": info,
            "probe": self.probe(encoder),
            "fit_frames": len(self.fit),
            "fit_source": self.fit.source,
            "test_frames": len(self.test),
            "cell_seconds": round(time.perf_counter() - start, 1),
        }


def r2_of(cell: dict) -> dict:
    return {
        t: round(cell["probe"][t]["r2"], 3) for t in TARGETS if cell["probe"].get(t, {}).get("r2") is not None
    }


def probe_curve(task: str, data: ProbeData, data_dir: Path, work_dir: Path, updates: int, every: int) -> dict:
    """Held-out R² along one default (three-camera, expert-data) pretraining run, probed every ``every``
    updates; also the run's own time (probing excluded) and its final encoder."""
    config = CurlConfig(updates=updates)
    frames = load_frames(data_dir / f"{task}_expert", config.cameras, config.image_size)
    rows = [{"update": 0, **data.probe(FrozenEncoder(CurlModel(config).query_encoder.eval(), config))}]
    probe_seconds = 0.0

    def on_log(update: int, model: CurlModel) -> None:
        nonlocal probe_seconds
        start = time.perf_counter()
        rows.append({"update": update, **data.probe(FrozenEncoder(model.query_encoder, config))})
        probe_seconds += time.perf_counter() - start
        print(f"{task} curve, update {update}: R² { ({t: rows[-1][t]['r2'] for t in TARGETS}) }", flush=True)

    load = os.getloadavg()[0]
    result = pretrain(config, frames.stacked(config.cameras), log_every=every, on_log=on_log)
    for row, logged in zip(rows[1:], result.history, strict=True):
        row.update(loss=logged["loss"], accuracy=logged["accuracy"])
    folder = work_dir / "encoders" / f"{task}_expert_gsi_curve"
    write_output(result, folder, data={"source": frames.source, "frames": len(frames)}, overwrite=True)
    return {
        "updates": updates,
        "rows": rows,
        "pretrain_seconds": round(result.seconds - probe_seconds, 1),
        "load_average_at_start": load,
        "load_average_at_end": os.getloadavg()[0],
        "folder": str(folder),
    }


def throughput(cameras: list[str], views: str = "stacked", repeats: int = 7) -> dict:
    """Frozen inference (batch 256, batch 1) and one batch-128 pretraining update, timed alone.

    Medians, and the fastest repeat (``*_min``: the closest to an otherwise idle machine when other jobs
    share the cores)."""
    config = CurlConfig(cameras=cameras, views=views)
    model = CurlModel(config)
    encoder = FrozenEncoder(model.query_encoder, config)
    images = {c: torch.randint(0, 256, (256, 3, 100, 100), dtype=torch.uint8) for c in cameras}
    one = {c: v[0].permute(1, 2, 0).numpy() for c, v in images.items()}

    def timed(fn, n=repeats) -> list[float]:
        fn()
        times = []
        for _ in range(n):
            start = time.perf_counter()
            fn()
            times.append(time.perf_counter() - start)
        return times

    batch_s = timed(lambda: encoder.encode(images))
    single_s = timed(lambda: encoder.encode(one), n=50)
    stacked = torch.cat([images[c][:128] for c in cameras], dim=1)
    generator = torch.Generator().manual_seed(0)
    optimizer = torch.optim.Adam(model.optim_params(), lr=1e-3, fused=True)
    parts: dict[str, list[float]] = {"crops": [], "forward": [], "backward": [], "adam_ema": []}
    for _ in range(repeats + 1):
        t0 = time.perf_counter()
        q, k = random_crop(stacked, 84, generator), random_crop(stacked, 84, generator)
        t1 = time.perf_counter()
        loss, _ = model.loss(q, k)
        t2 = time.perf_counter()
        optimizer.zero_grad()
        loss.backward()
        t3 = time.perf_counter()
        optimizer.step()
        model.update_key_encoder()
        t4 = time.perf_counter()
        for name, dt in zip(parts, (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
            parts[name].append(dt)
    update_ms = {name: 1000 * statistics.median(v[1:]) for name, v in parts.items()}
    totals = [sum(step) for step in zip(*(v[1:] for v in parts.values()), strict=True)]
    update_s, update_min_s = statistics.median(totals), min(totals)
    return {
        "cameras": cameras,
        "views": views,
        "inference_frames_per_s_batch256": 256 / statistics.median(batch_s),
        "inference_frames_per_s_batch256_min": 256 / min(batch_s),
        "inference_ms_batch1": 1000 * statistics.median(single_s),
        "inference_ms_batch1_min": 1000 * min(single_s),
        "center_crop_ms_batch128": 1000
        * statistics.median(timed(lambda: center_crop(stacked, 84).contiguous())),
        "update_ms": update_ms,
        "update_ms_total": 1000 * update_s,
        "update_ms_total_min": 1000 * update_min_s,
        "pretrain_frames_per_s": 128 / update_s,
        "pretrain_frames_per_s_min": 128 / update_min_s,
        "default_run_minutes_estimate": 1600 * update_s / 60,
        "default_run_minutes_estimate_min": 1600 * update_min_s / 60,
        "load_average": os.getloadavg()[0],
    }


def _r2_text(probe: dict, target: str) -> str:
    """'-' for a constant target, or one probed before the target existed (goal_from_gripper, ...)."""
    r2 = probe.get(target, {}).get("r2")
    return "-" if r2 is None else f"{r2:.3f}"


def markdown(results: dict) -> str:
    lines = [
        "| task | cameras | encoder | updates | R² gripper | R² block | R² goal | R² fingers | R² goal − gripper "
        "| R² block − gripper | final acc |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key, cell in results["cells"].items():
        task, camset, source = key.split("/")
        r2 = [_r2_text(cell["probe"], t) for t in TARGETS]
        acc = cell["encoder"].get("final_accuracy")
        cameras = cell["encoder"].get("cameras") or CAMERA_SETS[camset]
        lines.append(
            f"| {task} | {'+'.join(cameras)} | {source} | {cell['encoder']['updates']} | "
            + " | ".join(r2)
            + f" | {'-' if acc is None else f'{acc:.2f}'} |"
        )
    return "\n".join(lines)


def cm_markdown(results: dict, keys: list[str]) -> str:
    """Held-out RMSE in cm (x, y, z) of the block and the goal per cell, and the spread (predicting the mean)."""

    def cm(values: list[float] | None) -> str:
        return "-" if values is None else ", ".join(f"{100 * v:.1f}" for v in values)

    lines = [
        "| cell | block RMSE (cm) | block spread | goal RMSE (cm) | goal spread |",
        "|---|---|---|---|---|",
    ]
    for key in keys:
        probe = results["cells"][key]["probe"]
        row = [cm(probe[t].get(m)) for t in ("object_pos", "goal_pos") for m in ("rmse", "spread")]
        lines.append(f"| {key} | " + " | ".join(row) + " |")
    return "\n".join(lines)


def block_markdown(results: dict, keys: list[str]) -> str:
    """Held-out RMSE in cm of the block seen from the gripper, near the block (< 10 cm) and elsewhere
    (Euclidean; x, y, z; and the subset's spread, the RMSE of predicting its mean), with R² of it and of the
    block, and the goal's Euclidean RMSE and R²."""

    def cm(split: dict | None) -> str:
        if not split or split.get("rmse") is None:
            return "-"
        xyz, spread = (", ".join(f"{100 * v:.1f}" for v in split[k]) for k in ("rmse", "spread"))
        return f"{100 * split['rmse_euclidean']:.1f} ({xyz}; spread {spread}; {split['frames']} fr)"

    lines = [
        "| cell | updates | pretrain min | block − gripper RMSE cm, near (x, y, z) | elsewhere (x, y, z) "
        "| R² block − gripper | R² block | goal RMSE cm | R² goal |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for key in keys:
        cell = results["cells"][key]
        probe, info = cell["probe"], cell["encoder"]
        split = probe.get("object_from_gripper", {}).get("split", {})
        goal = probe["goal_pos"].get("rmse_euclidean")
        minutes = "-" if info.get("seconds") is None else f"{info['seconds'] / 60:.1f}"
        lines.append(
            f"| {key} | {info.get('updates')} | {minutes} | {cm(split.get('near'))} | {cm(split.get('elsewhere'))} | "
            f"{_r2_text(probe, 'object_from_gripper')} | {_r2_text(probe, 'object_pos')} | "
            f"{'-' if goal is None else f'{100 * goal:.1f}'} | {_r2_text(probe, 'goal_pos')} |"
        )
    return "\n".join(lines)


def curves_markdown(curves: dict) -> str:
    lines = []
    for key, curve in curves.items():
        lines += [
            f"{key}, held-out R² along one run ({curve['pretrain_seconds']:.0f} s for {curve['updates']} updates, "
            f"probing excluded; load average {curve['load_average_at_start']:.1f} at start):",
            "",
            "| updates | loss | acc | R² gripper | R² block | R² goal | R² fingers | R² goal − gripper "
            "| R² block − gripper |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for row in curve["rows"]:
            r2 = [_r2_text(row, t) for t in TARGETS]
            loss = f"{row['loss']:.3f}" if "loss" in row else "-"
            acc = f"{row['accuracy']:.2f}" if "accuracy" in row else "-"
            lines.append(f"| {row['update']} | {loss} | {acc} | " + " | ".join(r2) + " |")
        lines.append("")
    return "\n".join(lines)


def throughput_markdown(rows: dict) -> str:
    lines = [
        "| encoder input | update ms (median / min) | pretrain frames/s | 1600 updates, min | "
        "inference frames/s (batch 256) | inference ms (batch 1) | load avg |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        lines.append(
            f"| {name} ({r.get('views', 'stacked')}) | {r['update_ms_total']:.0f} / {r['update_ms_total_min']:.0f} | "
            f"{r['pretrain_frames_per_s']:.0f} | {r['default_run_minutes_estimate']:.1f} | "
            f"{r['inference_frames_per_s_batch256']:.0f} | {r['inference_ms_batch1']:.1f} | {r['load_average']:.1f} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data_dir", default="datasets", help="folder holding <task>_<mode> datasets")
    parser.add_argument("--tasks", nargs="*", default=["reach", "push", "pick_and_place"])
    parser.add_argument("--updates", type=int, default=1600, help="CURL updates per pretrained encoder")
    parser.add_argument("--heldout_episodes", type=int, default=5, help="held-out episodes per mode")
    parser.add_argument("--work_dir", default="outputs/encoder_probe")
    parser.add_argument("--out", default="benchmarks/results/encoder_probe.json")
    parser.add_argument("--curve", nargs="*", default=[], help="tasks to probe along one default run")
    parser.add_argument("--curve_updates", type=int, default=1600, help="updates of the --curve run")
    parser.add_argument("--curve_every", type=int, default=200, help="probe every N updates of it")
    parser.add_argument("--force", action="store_true", help="redo cells that already have a result")
    parser.add_argument("--encoders", nargs="*", default=[], help="encoder folders to probe as they are")
    parser.add_argument(
        "--fit_datasets",
        nargs="*",
        default=[],
        help="dataset folders to fit the probe on instead of the task's two 10-episode datasets (which hold "
        "only 20 goals: the goal's R² needs more episodes)",
    )
    parser.add_argument("--tag", default="folder", help="middle part of --encoders' cell keys")
    parser.add_argument(
        "--image_size",
        type=int,
        default=100,
        help="frame size of --encoders and --fit_datasets (held-out episodes are recorded at it)",
    )
    parser.add_argument(
        "--camera_rig",
        default=None,
        choices=sorted(RIGS),
        help="camera rig the held-out episodes are rendered with (that of --encoders and --fit_datasets, which "
        f"are checked against it; default: the recorder's, {DEFAULT_RIG!r}, unchecked)",
    )
    parser.add_argument(
        "--cameras",
        nargs="*",
        default=None,
        help="cameras of the fitting and held-out frames (default: the union of --encoders' cameras; all three "
        "for the pretrained cells)",
    )
    parser.add_argument(
        "--readout",
        choices=["linear", "mlp"],
        default="linear",
        help="the probe: ridge regression, or an MLP per target (the readout a policy applies; --encoders)",
    )
    parser.add_argument(
        "--redo_throughput", action="store_true", help="re-time throughput (e.g. on a quiet machine)"
    )
    args = parser.parse_args()
    if args.image_size != 100 and not args.encoders:
        parser.error("--image_size other than 100 probes --encoders only (the pretrained cells are 100 px)")
    import logging

    import datasets

    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    datasets.disable_progress_bars()  # LeRobot's per-load "Map" bars would drown the pretraining logs
    data_dir, work_dir, out = Path(args.data_dir), Path(args.work_dir), Path(args.out)

    results = json.loads(out.read_text()) if out.is_file() else {}
    results.update(
        machine=f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        torch=torch.__version__,
        torch_threads=torch.get_num_threads(),
        lerobot_o2o=lerobot_o2o.__version__,
        data_dir=str(data_dir),
        heldout={m: f"{args.heldout_episodes} episodes from seed {s}" for m, s in HELDOUT_SEEDS.items()},
        provenance=provenance(),
    )
    if args.camera_rig is not None:
        results["heldout_camera_rig"] = args.camera_rig
    results.setdefault("cells", {})

    def save() -> None:
        write_json(out, results)  # atomic: an interrupted run never leaves a half-written file

    timed = "gsi_per_view" in results.get("throughput", {})
    if args.redo_throughput or (not args.encoders and (not timed or args.force)):
        results["throughput"] = {name: throughput(cams) for name, cams in CAMERA_SETS.items()}
        results["throughput"]["gsi_per_view"] = throughput(CAMERA_SETS["gsi"], views="per_view", repeats=3)
        save()
        print(json.dumps(results["throughput"], indent=2), flush=True)

    folders = {Path(f): folder_encoder(Path(f)) for f in args.encoders}
    for folder, (encoder, _) in folders.items():
        check_rig(f"encoder {folder}", encoder.config.camera_rig, args.camera_rig)
    if args.cameras is not None:
        cams = list(args.cameras)
    elif folders:
        used = {c for encoder, _ in folders.values() for c in encoder.cameras}
        cams = [c for c in CAMERA_NAMES if c in used]
    else:
        cams = CAMERA_SETS["gsi"]

    def probe_data(task: str) -> ProbeData:
        from lerobot_o2o.data.load import dataset_camera_rig, open_dataset

        fit_roots = args.fit_datasets or [data_dir / f"{task}_{m}" for m in HELDOUT_SEEDS]
        size = args.image_size
        datasets_ = [open_dataset(None, Path(root)) for root in fit_roots]
        for root, dataset in zip(fit_roots, datasets_, strict=True):
            check_rig(f"fitting dataset {root}", dataset_camera_rig(dataset), args.camera_rig)
        fit = concat([load_frames(dataset, cams, size) for dataset in datasets_])
        heldout = [
            heldout_root(work_dir, task, m, args.heldout_episodes, size, cams, args.camera_rig)
            for m in HELDOUT_SEEDS
        ]
        return ProbeData(fit, concat([load_frames(root, cams, size) for root in heldout]), args.readout)

    if args.encoders:  # only these folders: the quick check of a variant
        keys = []
        for task in args.tasks:
            data = probe_data(task)
            for folder, (encoder, info) in folders.items():
                start = time.perf_counter()
                key = f"{task}/{args.tag}/{folder.name}"
                keys.append(key)
                results["cells"][key] = data.cell(encoder, info, start)
                save()
                print(f"{key}: R² {r2_of(results['cells'][key])}", flush=True)
        print("\n" + markdown(results))
        print("\n" + cm_markdown(results, keys))
        print("\n" + block_markdown(results, keys))
        return

    for task in args.tasks:
        todo = [
            (camset, source)
            for camset in CAMERA_SETS
            for source in ENCODERS
            if args.force or f"{task}/{camset}/{source}" not in results["cells"]
        ]
        if not todo:
            continue
        data = probe_data(task)
        for camset, source in todo:
            start = time.perf_counter()
            encoder, info = get_encoder(
                task, source, CAMERA_SETS[camset], args.updates, data_dir, work_dir, camset
            )
            key = f"{task}/{camset}/{source}"
            results["cells"][key] = data.cell(encoder, info, start)
            save()
            print(f"{key}: updates {info['updates']}, R² {r2_of(results['cells'][key])}", flush=True)

    for task in args.curve:
        key = f"{task}/gsi/expert"
        previous = results.get("curves", {}).get(key, {})
        if previous.get("updates") == args.curve_updates and not args.force:
            continue
        results.setdefault("curves", {})[key] = probe_curve(
            task, probe_data(task), data_dir, work_dir, args.curve_updates, args.curve_every
        )
        save()

    print("\n" + markdown(results))
    print("\n" + curves_markdown(results.get("curves", {})))
    print(throughput_markdown(results["throughput"]))
    print(f"\nwrote {out}")


if __name__ == "__main__":
    main()
