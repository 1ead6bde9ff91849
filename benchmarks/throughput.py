"""Throughput of the RL side: one update of O2O-TD3 / FERM-SAC / LeRobot's SAC on the same batch, and
end-to-end env steps/s and updates/s of short pixel training runs of O2O-TD3 and FERM in the same process.

    python benchmarks/throughput.py                 # both parts -> benchmarks/results/throughput.json
    python benchmarks/throughput.py --part updates  # the update micro-benchmark only (~1 min)
    python benchmarks/throughput.py --part state --task pick_and_place  # the true-state recipe (~1 min)
    python benchmarks/throughput.py --part finetune # updates that fine-tune the encoder (~5 min)
    python benchmarks/throughput.py --part precision --encoder outputs/encoders/reach_expert  # fp32 vs bf16
    python benchmarks/throughput.py --part encoder_cost --threads 2  # the encoder's share of a fine-tune update
    python benchmarks/throughput.py --part finetune --encoder outputs/encoders/reach_expert_keypoints_bf16 \
        --batch_size 128 --threads 2 --frozen_layers 0   # the o2o_finetune*_cpu cells' update
    python benchmarks/throughput.py --part collection --online_steps 1000 \
        --collection_encoders outputs/encoders/reach_expert outputs/encoders/reach_expert_64 \
        --dataset outputs/datasets/reach_expert_64   # pixel runs end to end against their render ceiling
    python benchmarks/throughput.py --part pixel_recipe --online_steps 10000  # the shipped pixel recipe's
        # online phase with evaluations in the background and in the trainer (its encoder: method.md)
    python benchmarks/throughput.py --part pixel_update --task pick_and_place  # an update of the PickAndPlace
        # pixel recipe, the frozen encoder's features kept per frame or computed at every update

The batch: 256 (O2O-TD3's batch size) transitions of 266-d features (the frozen 256-d CURL output + the
10-d robot state), 4-d actions. LeRobot's SAC (``lerobot.rl.algorithms.sac.SACAlgorithm`` with a
``GaussianActorConfig`` actor) reads the same features as its ``observation.state`` with no image encoder,
and its default critic/actor MLPs (256-256); ``ferm_sac`` is timed at FERM's 1024-1024 and at 256-256.
The end-to-end part needs ``outputs/encoders/reach_expert`` (``lerobot-o2o-pretrain``).
"""

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
OBS_DIM, ACTION_DIM, BATCH = 266, 4, 256


def _features():
    from lerobot.configs import FeatureType, PolicyFeature

    return (
        {
            "observation.state": PolicyFeature(FeatureType.STATE, (10,)),
            "observation.environment_state": PolicyFeature(FeatureType.ENV, (OBS_DIM - 10,)),
        },
        {"action": PolicyFeature(FeatureType.ACTION, (ACTION_DIM,))},
    )


def _batch(seed=0):
    g = torch.Generator().manual_seed(seed)
    return {
        "obs": torch.randn(BATCH, OBS_DIM, generator=g),
        "action": torch.rand(BATCH, ACTION_DIM, generator=g) * 2 - 1,
        "reward": -torch.ones(BATCH),
        "next_obs": torch.randn(BATCH, OBS_DIM, generator=g),
        "terminal": torch.zeros(BATCH),
    }


def _time(step, repeats: int, warmup: int = 10) -> float:
    for _ in range(warmup):
        step()
    times = []
    for _ in range(repeats):
        tic = time.perf_counter()
        step()
        times.append(time.perf_counter() - tic)
    return 1000 * statistics.median(times)


def _ours(policy, loss_fn, b):
    optim = policy.make_optimizer()

    def step():
        loss, _ = loss_fn(b)
        optim.zero_grad(set_to_none=True)
        loss.backward()
        optim.step()
        policy.update()

    return step


def update_benchmark(repeats: int) -> dict:
    from lerobot.policies.gaussian_actor.configuration_gaussian_actor import GaussianActorConfig
    from lerobot.policies.gaussian_actor.modeling_gaussian_actor import GaussianActorPolicy
    from lerobot.rl.algorithms.sac.configuration_sac import SACAlgorithmConfig
    from lerobot.rl.algorithms.sac.sac_algorithm import SACAlgorithm

    from lerobot_o2o.policies.batch import Batch
    from lerobot_o2o.policies.ferm_sac.configuration_ferm_sac import FermSACConfig
    from lerobot_o2o.policies.ferm_sac.modeling_ferm_sac import FermSACPolicy
    from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config
    from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy

    inputs, outputs = _features()
    b = _batch()
    results = {}
    td3 = O2OTD3Policy(O2OTD3Config(device="cpu", input_features=inputs, output_features=outputs))
    results["o2o_td3 (256-256, policy delay 2)"] = _time(
        _ours(td3, lambda b: td3.td3_loss(Batch(**b), td3.config.offline_steps + 1), b), repeats
    )
    for hidden in ([256, 256], [1024, 1024]):
        cfg = FermSACConfig(device="cpu", hidden_dims=hidden, input_features=inputs, output_features=outputs)
        sac = FermSACPolicy(cfg)
        results[f"ferm_sac ({hidden[0]}-{hidden[1]}, actor every 2)"] = _time(
            _ours(sac, lambda b, sac=sac: sac.sac_loss(**b), b), repeats
        )

    # LeRobot's SAC on the same features: observation.state = the 266-d vector, no image encoder.
    from lerobot.configs import FeatureType, PolicyFeature

    lr_cfg = GaussianActorConfig(
        device="cpu",
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (OBS_DIM,))},
        output_features=outputs,
        dataset_stats=None,
    )
    actor = GaussianActorPolicy(lr_cfg)
    algo_cfg = SACAlgorithmConfig.from_policy_config(lr_cfg)
    algo_cfg.policy_update_freq = 2  # like ours: the actor every second update
    algo = SACAlgorithm(actor, algo_cfg)
    algo.make_optimizers_and_scheduler()
    lr_batch = {
        "action": b["action"],
        "reward": b["reward"],
        "state": {"observation.state": b["obs"]},
        "next_state": {"observation.state": b["next_obs"]},
        "done": b["terminal"],
    }

    def lerobot_step():
        algo.update(iter([lr_batch]))

    results["lerobot SAC (its default 256-256 MLPs, policy_update_freq 2)"] = _time(lerobot_step, repeats)
    base = results["o2o_td3 (256-256, policy delay 2)"]
    return {
        "ms_per_update": {k: round(v, 2) for k, v in results.items()},
        "ratio_to_o2o_td3": {k: round(v / base, 2) for k, v in results.items()},
        "batch": BATCH,
        "feature_dim": OBS_DIM,
        "torch_threads": torch.get_num_threads(),
    }


def state_recipe(task: str, online_steps: int, repeats: int) -> dict:
    """The shipped true-state recipe (configs/recipes/<task>_state.json): one update (IBRL targets, HER batch,
    3x256 LayerNorm twin critics) on the demo buffer, then ``online_steps`` online steps end to end (env
    step, acting, buffer insert, update) and one 20-episode evaluation."""
    import tempfile

    import draccus

    from lerobot_o2o.rl.trainer import TrainConfig, Trainer

    with tempfile.TemporaryDirectory() as tmp:
        cfg = draccus.parse(
            TrainConfig,
            args=[
                f"--config_path={ROOT / 'configs' / 'recipes' / f'{task}_state.json'}",
                f"--online_steps={online_steps}",
                f"--eval.every={10 * online_steps}",
                f"--checkpoint_every={10 * online_steps}",
                f"--output_dir={tmp}/run",
                "--policy.offline_steps=50",
            ],
        )
        trainer = Trainer(cfg)
        trainer.load_demos()
        trainer.run_offline()
        trainer.policy.freeze_anchor()
        t = cfg.policy.offline_steps + 1  # an online update (the hand-over's: the anchor's BC term too)
        update = _time(lambda: trainer.update(t), repeats)
        trainer.policy.num_updates.zero_()
        start = time.perf_counter()
        trainer.run_online()
        online = time.perf_counter() - start
        start = time.perf_counter()
        trainer.evaluate()
        evaluation = time.perf_counter() - start
        trainer.close()
    return {
        "task": task,
        "ms_per_update": round(update, 2),
        "online_env_steps_per_s": round(online_steps / online, 1),
        "ms_per_online_step": round(1000 * online / online_steps, 2),
        "seconds_per_evaluation_of_20_episodes": round(evaluation, 2),
        "torch_threads": torch.get_num_threads(),
    }


def _op_shares(step, repeats: int, top: int = 15) -> dict[str, float]:
    """torch.profiler over ``repeats`` calls of ``step``: the ``top`` ops by their own CPU time, each as a share
    (%) of all ops' time, keyed by op and input shapes (a conv's forward and backward are separate ops)."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        for _ in range(repeats):
            step()
    events = prof.key_averages(group_by_input_shape=True)
    total = sum(e.self_cpu_time_total for e in events)
    ranked = sorted(events, key=lambda e: e.self_cpu_time_total, reverse=True)[:top]
    return {f"{e.key} {e.input_shapes}": round(100 * e.self_cpu_time_total / total, 1) for e in ranked}


def pixel_recipe_update(repeats: int, task: str = "pick_and_place") -> dict:
    """ms per update of the shipped pixel recipe (configs/recipes/<task>_pixels.json: the encoder fine-tuned,
    the anchor and IBRL's second actor on the frozen end-of-offline encoder) in its hand-over, on the demo
    buffer: with the frozen encoder's features kept per frame by the buffer (``ReplayBuffer.cache_frames``,
    what the trainer does) and computed at every update instead; then the ops' shares of an update's time."""
    import draccus

    from lerobot_o2o.rl.trainer import TrainConfig, Trainer

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        config = ROOT / "configs" / "recipes" / f"{task}_pixels.json"
        args = [f"--output_dir={tmp}/run", "--env_process=false", "--eval.background=false"]
        trainer = Trainer(draccus.parse(TrainConfig, str(config), args=[*args, "--eval.episodes=1"]))
        trainer.load_demos()
        t = trainer.policy.config.offline_steps + trainer.policy.config.transition_steps // 2
        kept = trainer.buffer.cache_frames
        for name, cache in (("computed_every_update", lambda encode: None), ("kept_per_frame", kept)):
            trainer.buffer.cache_frames = cache
            out[name] = round(_time(lambda: trainer.update(t), repeats, warmup=3), 1)
            print(f"{name}: {out[name]} ms/update", flush=True)
        cached, ops = trainer.buffer.num_cached, _op_shares(lambda: trainer.update(t), repeats)
        trainer.close()
    return {
        "ms_per_update": out,
        "op_shares_kept_per_frame": ops,
        "frames_kept": cached,
        "config": str(config.relative_to(ROOT)),
        "batch": trainer.cfg.batch_size,
        "threads": torch.get_num_threads(),
    }


def end_to_end(online_steps: int) -> dict:
    from lerobot_o2o.policies.ferm_sac.configuration_ferm_sac import FermSACConfig
    from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config
    from lerobot_o2o.rl.trainer import DatasetConfig, EvalConfig, TrainConfig, train

    encoder = ROOT / "outputs" / "encoders" / "reach_expert"
    if not encoder.exists():
        raise SystemExit(
            f"{encoder} is missing: run lerobot-o2o-pretrain --config_path=configs/data/pretrain/reach.json"
        )
    out = {}
    for name, policy in (
        (
            "o2o_td3",
            O2OTD3Config(device="cpu", encoder_path=str(encoder), offline_steps=0, transition_steps=0),
        ),
        ("ferm_sac (1024-1024)", FermSACConfig(device="cpu", encoder_path=str(encoder))),
    ):
        with tempfile.TemporaryDirectory() as tmp:
            cfg = TrainConfig(
                task="reach",
                dataset=DatasetConfig(root=str(ROOT / "datasets" / "reach_expert")),
                policy=policy,
                online_steps=online_steps,
                batch_size=256 if name == "o2o_td3" else 128,
                eval=EvalConfig(every=10 * online_steps, episodes=1),
                checkpoint_every=10 * online_steps,
                output_dir=str(Path(tmp) / "run"),
            )
            run = train(cfg)
            summary = json.loads((run / "summary.json").read_text())
        out[name] = {
            "online_env_steps_per_s": round(summary["online_env_steps_per_s"], 1),
            "updates_per_s": round(summary["updates_per_s"], 1),
            "online_steps": online_steps,
        }
    return out


COLLECTION_SETTINGS = {
    # name: (the encoder's image size, policy fields); the encoders' weights do not change the cost
    "frozen_100px": (100, {}),
    "frozen_64px": (64, {}),
    "finetune_64px_frozen2": (64, {"finetune_encoder": True, "frozen_conv_layers": 2}),
}


def _rates(summary: dict) -> dict:
    """A run's ``summary.json`` rates: env steps/s (end to end, without evaluations), updates/s, the
    render+physics ceiling and the share of it reached."""
    keys = (
        "online_env_steps_per_s",
        "collection_env_steps_per_s",
        "updates_per_s",
        "env_ceiling_steps_per_s",
    )
    return {
        **{k: round(summary[k], 1) for k in keys},
        "collection_share": round(summary["collection_share"], 3),
    }


def collection(online_steps: int, encoders: dict[int, Path], datasets: dict[int, Path], threads: int) -> dict:
    """Pixel training end to end on Reach (three views), the env in the trainer's process against its own
    process (``env_process``): ``online_steps`` env steps with one 20-episode evaluation at the end (a
    run's 1 per 1000 steps), against the collection ceiling that the same run measures (the training env's
    own render+physics time per step)."""
    from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config
    from lerobot_o2o.rl.trainer import DatasetConfig, EvalConfig, TrainConfig, train

    out = {}
    for name, (size, fields) in COLLECTION_SETTINGS.items():
        for env_process in (False, True):
            policy = O2OTD3Config(
                device="cpu", encoder_path=str(encoders[size]), offline_steps=10, transition_steps=0, **fields
            )
            with tempfile.TemporaryDirectory() as tmp:
                cfg = TrainConfig(
                    task="reach",
                    dataset=DatasetConfig(root=str(datasets[size])),
                    policy=policy,
                    online_steps=online_steps,
                    batch_size=128 if fields else 256,
                    eval=EvalConfig(every=online_steps, episodes=20),
                    checkpoint_every=10 * online_steps,
                    output_dir=str(Path(tmp) / "run"),
                    torch_threads=threads,
                    env_process=env_process,
                )
                summary = json.loads((train(cfg) / "summary.json").read_text())
            row = _rates(summary)
            out[f"{name}/env_process_{'on' if env_process else 'off'}"] = row
            print(name, "env_process", env_process, row, flush=True)
    out["online_steps"], out["torch_threads"] = online_steps, threads
    return out


def pixel_recipe(
    online_steps: int, config: Path = ROOT / "configs" / "recipes" / "reach_pixels.json"
) -> dict:
    """The shipped label-free pixel recipe's online phase, ``online_steps`` env steps from one end-of-offline
    checkpoint, with its evaluations in their own process (``eval.background``, the default from pixels) and
    in the trainer's and the env process: env steps/s end to end against the render+physics ceiling each
    run measured, and whether the two eval logs are identical (they must be)."""
    import draccus

    from lerobot_o2o.rl.trainer import TrainConfig, train

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "offline"
        train(draccus.parse(TrainConfig, str(config), args=["--online_steps=0", f"--output_dir={base}"]))
        logs = {}
        for background in (True, False):
            run = Path(tmp) / f"background_{background}"
            args = [
                f"--branch_from={base / 'offline_checkpoint'}",
                f"--online_steps={online_steps}",
                f"--eval.background={str(background).lower()}",
                f"--output_dir={run}",
            ]
            summary = json.loads(
                (train(draccus.parse(TrainConfig, str(config), args=args)) / "summary.json").read_text()
            )
            row = _rates(summary)
            out[f"{'background' if background else 'sync'}_eval"] = row
            logs[background] = (run / "eval.jsonl").read_text()
            print("background" if background else "sync", row, flush=True)
    out["eval_logs_identical"] = logs[True] == logs[False]
    out["online_steps"], out["config"] = online_steps, str(config.relative_to(ROOT))
    return out


FINETUNE_SETTINGS = (None, 4, 3, 2, 1, 0)  # the frozen encoder, then frozen_conv_layers 4 ... 0


def finetune_benchmark(
    repeats: int,
    encoder: Path,
    batch_size: int = 256,
    settings: tuple = FINETUNE_SETTINGS,
    dataset: Path = ROOT / "datasets" / "reach_expert",
) -> dict:
    """ms per O2O-TD3 update (Reach demos in the buffer) per setting: None = the encoder frozen (stored
    features), k = fine-tuned through the critic with its first k convs frozen (stored maps; 0: images).
    ``dataset`` holds the demos, recorded at the encoder's image size."""
    from lerobot_o2o.rl.trainer import DatasetConfig, TrainConfig, Trainer

    if not encoder.exists():
        raise SystemExit(f"{encoder} is missing: make it with lerobot-o2o-pretrain (README)")
    out = {}
    for frozen in settings:
        with tempfile.TemporaryDirectory() as tmp:
            cfg = TrainConfig(
                task="reach",
                dataset=DatasetConfig(root=str(dataset)),
                output_dir=str(Path(tmp) / "run"),
                torch_threads=torch.get_num_threads(),
                batch_size=batch_size,
            )
            cfg.policy.device, cfg.policy.encoder_path = "cpu", str(encoder)
            cfg.policy.finetune_encoder = frozen is not None
            cfg.policy.frozen_conv_layers = frozen or 0
            trainer = Trainer(cfg)
            trainer.load_demos()
            name = "frozen encoder" if frozen is None else f"fine-tuned, frozen_conv_layers={frozen}"
            out[name] = round(_time(lambda trainer=trainer: trainer.update(1), repeats, warmup=3), 1)
            trainer.close()
            print(f"{name}: {out[name]} ms/update", flush=True)
    return {
        "ms_per_update": out,
        "batch": batch_size,
        "threads": torch.get_num_threads(),
        "encoder": str(encoder),
    }


def precision_benchmark(repeats: int, encoder: Path) -> dict:
    """The same encoder in float32 and under bfloat16 autocast (``CurlConfig.autocast_bf16``): ms to encode
    the 4 random crops of one new frame (what a frozen-encoder RL step does), a batch of 256 frames, and one
    fine-tuning forward + backward at batch 128."""
    import dataclasses

    from lerobot_o2o.encoders.checkpoint import load_encoder
    from lerobot_o2o.encoders.model import CameraEncoder

    if not encoder.exists():
        raise SystemExit(f"{encoder} is missing: make it with lerobot-o2o-pretrain (README)")
    weights, config = load_encoder(encoder)
    frames = torch.randint(0, 256, (256, config.in_channels, config.image_size, config.image_size))
    frames = frames.to(torch.uint8)
    out = {}
    for bf16 in (False, True):
        model = CameraEncoder(dataclasses.replace(config, autocast_bf16=bf16))
        model.encoder.load_state_dict(weights.state_dict())

        @torch.no_grad()
        def crops(model=model):
            model.encode_stacked(frames[:1].expand(4, -1, -1, -1), random_crop=True)

        @torch.no_grad()
        def batch(model=model):
            model.encode_stacked(frames)

        def update(model=model):
            model.zero_grad(set_to_none=True)
            model.encode_stacked(frames[:128], random_crop=True).sum().backward()

        name = "bf16 autocast" if bf16 else "float32"
        out[name] = {
            "4 crops of one frame (ms)": round(_time(crops, repeats * 5, warmup=3), 2),
            "256 frames (ms)": round(_time(batch, repeats, warmup=1), 1),
            "fine-tune fwd+bwd, 128 crops (ms)": round(_time(update, repeats, warmup=1), 1),
        }
        print(name, out[name], flush=True)
    return {"encoder": str(encoder), **out}


ENCODER_SHAPES = (  # (image_size, crop_size, strided_layers, num_filters): FERM's, then cheaper ones
    (100, 84, 1, 32),
    (100, 84, 2, 32),
    (100, 84, 2, 16),
    (64, 56, 1, 32),
    (64, 56, 2, 32),
    (64, 56, 2, 16),
)


def encoder_cost_benchmark(repeats: int, batch_size: int = 128) -> dict:
    """The encoder's share of one fine-tuning update, per input size and architecture (random weights, random
    frames of the three stacked views; the cost does not depend on the content): the trained encoder's
    forward + backward on ``batch_size`` random crops and the target encoder's forward on as many, in float32,
    with and without ``channels_last``."""
    from lerobot_o2o.encoders.config import CurlConfig
    from lerobot_o2o.encoders.model import CameraEncoder

    out = {}
    for image, crop, strided, filters in ENCODER_SHAPES:
        config = CurlConfig(
            image_size=image,
            crop_size=crop,
            strided_layers=strided,
            num_filters=filters,
            readout="spatial_softmax",
        )
        frames = torch.randint(0, 256, (batch_size, 9, image, image), dtype=torch.uint8)
        for channels_last in (False, True):
            config.channels_last = channels_last
            model, target = CameraEncoder(config), CameraEncoder(config).requires_grad_(False)

            def update(model=model, target=target, frames=frames):
                model.zero_grad(set_to_none=True)
                model.encode_stacked(frames, random_crop=True).sum().backward()
                with torch.no_grad():
                    target.encode_stacked(frames, random_crop=True)

            name = f"{image}px/crop{crop}/strided{strided}/filters{filters}" + (
                "/channels_last" if channels_last else ""
            )
            out[name] = round(_time(update, repeats, warmup=2), 1)
            print(f"{name}: {out[name]} ms", flush=True)
    return {"ms_encoder_share_of_update": out, "batch": batch_size, "threads": torch.get_num_threads()}


def main() -> None:
    sys.path.insert(0, str(ROOT))
    import lerobot_policy_o2o  # noqa: F401

    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--part",
        choices=[
            "updates",
            "e2e",
            "state",
            "finetune",
            "precision",
            "encoder_cost",
            "collection",
            "pixel_recipe",
            "pixel_update",
            "all",
        ],
        default="all",
    )
    parser.add_argument("--task", default="pick_and_place", help="the state part's task")
    parser.add_argument(
        "--encoder",
        type=Path,
        default=ROOT / "outputs" / "encoders" / "reach_expert_keypoints",
        help="the encoder of the fine-tuning part (a keypoint readout: its head is what frozen convs leave)",
    )
    parser.add_argument("--repeats", type=int, default=100)
    parser.add_argument("--batch_size", type=int, default=256, help="the fine-tuning part's batch")
    parser.add_argument(
        "--frozen_layers",
        type=int,
        nargs="+",
        default=None,
        help="the fine-tuning part's frozen_conv_layers settings (default: the frozen encoder, then 4 ... 0)",
    )
    parser.add_argument(
        "--dataset",
        type=Path,
        default=ROOT / "datasets" / "reach_expert",
        help="the fine-tuning part's Reach demos, at the encoder's image size (e.g. one recorded with --image_size=64)",
    )
    parser.add_argument("--online_steps", type=int, default=500)
    parser.add_argument(
        "--collection_encoders",
        type=Path,
        nargs=2,
        default=(
            ROOT / "outputs" / "encoders" / "reach_expert",
            ROOT / "outputs" / "encoders" / "reach_expert_64",
        ),
        help="the collection part's encoders at 100 px and at 64 px (16 filters, 2 strided convs)",
    )
    parser.add_argument(
        "--threads", type=int, default=1, help="torch threads (the trainer's default from pixels is 1)"
    )
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "throughput.json")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    result = json.loads(args.out.read_text()) if args.out.exists() else {}
    if args.part in ("updates", "all"):
        result["updates"] = update_benchmark(args.repeats)
        print(json.dumps(result["updates"], indent=2))
    if args.part in ("e2e", "all"):
        result["end_to_end_pixels_reach"] = end_to_end(args.online_steps)
        print(json.dumps(result["end_to_end_pixels_reach"], indent=2))
    if args.part in ("state", "all"):
        result[f"state_recipe_{args.task}"] = state_recipe(args.task, args.online_steps, args.repeats)
        print(json.dumps(result[f"state_recipe_{args.task}"], indent=2))
    if args.part == "finetune":  # ~5 min: not part of "all"
        settings = FINETUNE_SETTINGS if args.frozen_layers is None else tuple(args.frozen_layers)
        default = args.batch_size == 256 and args.frozen_layers is None and args.threads == 1
        key = (
            "finetune_updates" if default else f"finetune_updates/{args.encoder.name}/batch{args.batch_size}"
        )
        key += "" if args.threads == 1 else f"/threads{args.threads}"
        # runs that differ only in the frozen layers are different cells
        key += "" if args.frozen_layers is None else "/frozen" + "-".join(map(str, settings))
        result[key] = finetune_benchmark(
            max(args.repeats // 10, 3), args.encoder, args.batch_size, settings, args.dataset
        )
    if args.part == "collection":  # ~5 min; encoders: any two at 100 and 64 px (e.g. --curl.updates=0)
        encoders = {100: args.collection_encoders[0], 64: args.collection_encoders[1]}
        datasets = {100: ROOT / "datasets" / "reach_expert", 64: args.dataset}
        result["collection_reach"] = collection(args.online_steps, encoders, datasets, args.threads)
    if args.part == "pixel_recipe":  # ~10 min at 10k steps; the recipe's encoder and demos (method.md)
        result["pixel_recipe_run_reach_background_eval"] = pixel_recipe(args.online_steps)
    if args.part == "pixel_update":  # ~2 min
        result[f"pixel_recipe_update_{args.task}"] = pixel_recipe_update(max(args.repeats // 4, 5), args.task)
    if args.part == "precision":  # ~1 min
        result["encoder_precision"] = precision_benchmark(max(args.repeats // 20, 3), args.encoder)
    if args.part == "encoder_cost":  # ~1 min
        key = "encoder_cost" + ("" if args.threads == 1 else f"/threads{args.threads}")
        result[key] = encoder_cost_benchmark(max(args.repeats // 10, 3))
    result["note"] = (
        "medians on this machine kind (2 CPU cores); other jobs may have shared the cores: compare within one run"
    )
    from lerobot_o2o.utils.io import write_json

    write_json(args.out, result)


if __name__ == "__main__":
    main()
