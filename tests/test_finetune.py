"""Fine-tuning the encoder through the critic: stored conv maps equal encoding image crops, only the layers
that should learn do, the actor's loss never reaches the encoder, and the trainer runs it end to end."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature
from policy_helpers import ACTION_OUTPUT

import lerobot_policy_o2o  # noqa: F401  (registers the policies)
from lerobot_o2o.encoders.checkpoint import load_encoder, save_encoder
from lerobot_o2o.encoders.config import CurlConfig
from lerobot_o2o.encoders.model import CameraEncoder, PixelEncoder
from lerobot_o2o.policies.batch import Batch
from lerobot_o2o.policies.ferm_sac.configuration_ferm_sac import FermSACConfig
from lerobot_o2o.policies.ferm_sac.modeling_ferm_sac import FermSACPolicy
from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config, O2OTrials
from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy

CAMERAS = ["global", "wrist", "goal"]
# small: 40 px images, 32 px crops (maps 19 -> 17 -> 15 -> 13 over the whole image, 9 for a crop)
TINY = dict(image_size=40, crop_size=32, num_filters=4, feature_dim=8, num_keypoints=4, updates=0)


@pytest.mark.parametrize("readout", ["flatten", "spatial_softmax"])
@pytest.mark.parametrize("views", ["stacked", "per_view"])
@pytest.mark.parametrize("strided_layers", [1, 2])
def test_cropped_maps_of_the_whole_image_equal_encoding_the_image_crop(readout, views, strided_layers):
    torch.manual_seed(0)
    config = CurlConfig(readout=readout, views=views, strided_layers=strided_layers, **TINY)
    encoder = CameraEncoder(config)
    images = torch.randint(0, 256, (3, 9, 40, 40), dtype=torch.uint8)
    centre = encoder.encode_stacked(images)
    for layers in range(5):
        maps = encoder.maps(images, layers)
        torch.testing.assert_close(encoder.encode_maps(maps, layers), centre, rtol=0, atol=1e-6)
        if layers:  # an off-centre crop of the maps is the image crop at 2 (or 4: two strides) x the offset
            step = config.downsampling(layers)
            top, left = 1, 2
            side = maps.shape[-1] - (40 - 32) // step
            from_maps = encoder.encoder.head(maps[..., top : top + side, left : left + side], layers)
            crop = images[..., step * top : step * top + 32, step * left : step * left + 32]
            torch.testing.assert_close(from_maps, encoder.encoder(crop), rtol=0, atol=1e-6)


def pixel_policy(
    tmp_path: Path,
    cls=O2OTD3Policy,
    config_class=O2OTD3Config,
    finetune_encoder=True,
    environment_state=0,
    **kwargs,
):
    """``environment_state``: the width of an observation.environment_state input (0: none)."""
    curl = CurlConfig(readout="spatial_softmax", **TINY)
    torch.manual_seed(0)
    save_encoder(PixelEncoder(curl), curl, tmp_path / "encoder")
    inputs = {f"observation.images.{c}": PolicyFeature(FeatureType.VISUAL, (3, 40, 40)) for c in CAMERAS}
    inputs["observation.state"] = PolicyFeature(FeatureType.STATE, (10,))
    if environment_state:
        inputs["observation.environment_state"] = PolicyFeature(FeatureType.ENV, (environment_state,))
    config = config_class(
        device="cpu",
        push_to_hub=False,
        input_features=inputs,
        output_features=ACTION_OUTPUT,
        encoder_path=str(tmp_path / "encoder"),
        finetune_encoder=finetune_encoder,
        **kwargs,
    )
    return cls(config)


def replay_batch(policy, n=16, seed=0) -> Batch:
    g = torch.Generator().manual_seed(seed)
    images = {k: torch.randint(0, 256, (2 * n, 3, 40, 40), generator=g, dtype=torch.uint8)
              for k in policy.config.camera_keys}  # fmt: skip
    frames = policy.replay_frames(images)
    return Batch(
        obs=torch.randn(n, 10, generator=g),
        action=torch.rand(n, 4, generator=g) * 2 - 1,
        reward=-torch.ones(n),
        next_obs=torch.randn(n, 10, generator=g),
        terminal=torch.zeros(n),
        is_demo=torch.ones(n, dtype=torch.bool),
        obs_frames=frames[:n],
        next_frames=frames[n:],
    )


@pytest.mark.parametrize("frozen", [0, 3, 4])
def test_only_the_layers_after_the_frozen_convs_learn_and_only_from_the_critic(tmp_path, frozen):
    policy = pixel_policy(tmp_path, frozen_conv_layers=frozen)
    encoder = policy.encoder.encoder
    learning = {n for n, p in encoder.named_parameters() if p.requires_grad}
    convs_learning = {n.split(".")[1] for n in learning if n.startswith("convs.")}
    assert convs_learning == {str(i) for i in range(frozen, 4)}
    assert {"fc.weight", "ln.weight", "spatial_softmax.keypoints.weight"} <= learning
    assert not any(p.requires_grad for p in policy.encoder_target.parameters())
    b = replay_batch(policy)
    expected = (9, 40, 40) if frozen == 0 else (4, 13 + 2 * (4 - frozen), 13 + 2 * (4 - frozen))
    assert tuple(b.obs_frames.shape[1:]) == expected
    assert b.obs_frames.dtype == (torch.uint8 if frozen == 0 else torch.float16)

    def encoder_grads(update_actor: bool) -> dict[str, torch.Tensor]:
        policy.zero_grad(set_to_none=True)
        torch.manual_seed(1)  # the same target-policy noise and crops in both calls
        loss, _ = policy.rl_loss(b, t=1, update_actor=update_actor)
        loss.backward()
        return {n: p.grad.clone() for n, p in encoder.named_parameters() if p.requires_grad}

    with_actor, critic_only = encoder_grads(True), encoder_grads(False)
    assert policy.target_update is None  # (the second call: critics only); the first updated the actor
    assert all(g.abs().sum() > 0 for g in critic_only.values())  # the TD loss trains the encoder ...
    for name, grad in critic_only.items():  # ... and the actor's loss adds nothing to it
        torch.testing.assert_close(with_actor[name], grad)


def test_the_target_encoder_follows_by_ema_with_the_critic_targets(tmp_path):
    policy = pixel_policy(tmp_path, frozen_conv_layers=4, encoder_tau=0.5)
    optimizer = policy.make_optimizer()
    before = {n: p.clone() for n, p in policy.encoder_target.named_parameters()}
    loss, _ = policy.rl_loss(replay_batch(policy), t=1)
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    policy.update()
    for (name, target), online in zip(
        policy.encoder_target.named_parameters(), policy.encoder.parameters(), strict=True
    ):
        torch.testing.assert_close(target, 0.5 * before[name] + 0.5 * online)


def test_ferm_sac_fine_tunes_the_same_way(tmp_path):
    policy = pixel_policy(tmp_path, FermSACPolicy, FermSACConfig, frozen_conv_layers=3)
    optimizer = policy.make_optimizer()
    head = policy.encoder.encoder.fc.weight.clone()
    frozen = policy.encoder.encoder.convs[0].weight.clone()
    loss, _ = policy.rl_loss(replay_batch(policy), t=1)
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    assert not torch.equal(policy.encoder.encoder.fc.weight, head)
    assert torch.equal(policy.encoder.encoder.convs[0].weight, frozen)


def test_bad_fine_tuning_configs_are_refused(tmp_path):
    with pytest.raises(ValueError, match="frozen_conv_layers=-1 must be >= 0"):
        O2OTD3Config(frozen_conv_layers=-1)
    with pytest.raises(ValueError, match=r"the encoder has 4 conv layers: use 0\.\.4"):
        pixel_policy(tmp_path, frozen_conv_layers=5)


@pytest.mark.slow
def test_trainer_fine_tunes_end_to_end_resumes_exactly_and_the_policy_reloads_with_its_encoder(
    tmp_path, monkeypatch
):
    from trainer_helpers import small_config, train_killed_at_update

    from lerobot_o2o.rl import trainer as trainer_module

    curl = CurlConfig(num_filters=4, feature_dim=16, readout="spatial_softmax", num_keypoints=8, updates=0)
    save_encoder(PixelEncoder(curl), curl, tmp_path / "encoder")

    def config(out):  # the shipped pixel recipe's pieces: the anchor and IBRL's actor on the frozen encoder
        cfg = small_config(out, env_process=False)  # child processes: their own tests
        cfg.eval.background = False
        cfg.online_steps, cfg.checkpoint_every = 20, 10
        cfg.eval.every, cfg.eval.episodes = 10, 1
        cfg.policy.offline_steps, cfg.policy.transition_steps = 5, 10
        cfg.policy.encoder_path = str(tmp_path / "encoder")
        cfg.policy.finetune_encoder, cfg.policy.frozen_conv_layers = True, 3
        cfg.policy.anchor_frozen_encoder = cfg.policy.best_of_actors = True
        return cfg

    out = trainer_module.train(config(tmp_path / "run"))
    policy = O2OTD3Policy.from_pretrained(out / "policy")
    with np.load(out / "checkpoint" / "buffer.npz") as buffer:
        assert buffer["frames"].shape[1:] == (4, 45, 45)  # the 3 frozen convs' maps of each 100 px frame
        assert buffer["frames"].dtype == np.float16 and buffer["features"].shape[1:] == (1, 0)
        # the frozen end-of-offline encoder's features of every frame but the one stored after the last
        # update (the next update would compute it), computed once and kept
        assert buffer["cached"].shape == (len(buffer["frames"]) - 1, 16)
        frames = torch.as_tensor(buffer["frames"][:-1])
        expected = policy.encoder_offline.encode_maps(frames, 3)  # (in one batch: float-level differences)
        torch.testing.assert_close(torch.as_tensor(buffer["cached"]), expected, rtol=1e-4, atol=1e-4)

    # killed after the checkpoint at env step 10 and resumed: the rows and weights of the uninterrupted run
    train_killed_at_update(config(tmp_path / "killed"), monkeypatch, 5 + 13)
    resumed = config(tmp_path / "killed")
    resumed.resume = True
    again = trainer_module.train(resumed)
    assert (again / "eval.jsonl").read_text() == (out / "eval.jsonl").read_text()
    again_policy = O2OTD3Policy.from_pretrained(again / "policy")
    for name, weight in policy.state_dict().items():
        torch.testing.assert_close(again_policy.state_dict()[name], weight, rtol=0, atol=0, msg=name)
    initial, _ = load_encoder(tmp_path / "encoder")
    for name, weight in initial.state_dict().items():
        learned = policy.encoder.encoder.state_dict()[name]
        assert torch.equal(weight, learned) == name.startswith(("convs.0", "convs.1", "convs.2")), name
    images = {k: torch.rand(2, 3, 100, 100) for k in policy.config.camera_keys}
    batch = {**images, "observation.state": torch.zeros(2, 10)}
    again = O2OTD3Policy.from_pretrained(out / "policy")
    torch.testing.assert_close(policy.select_action(batch), again.select_action(batch), rtol=0, atol=0)


def test_lerobot_train_steps_fine_tune_through_the_target_encoder_for_the_next_frame(tmp_path):
    policy = pixel_policy(tmp_path, frozen_conv_layers=0)
    n = 8
    batch = {k: torch.rand(n, 2, 3, 40, 40) for k in policy.config.camera_keys}
    batch |= {
        "observation.state": torch.randn(n, 2, 10),
        "observation.state_is_pad": torch.zeros(n, 2, dtype=torch.bool),
        "action": torch.rand(n, 4) * 2 - 1,
        "next.reward": -torch.ones(n),
    }
    transitions = policy.lerobot_train_batch(batch)
    assert transitions.obs.requires_grad and not transitions.next_obs.requires_grad
    loss, _ = policy.forward(batch)
    loss.backward()
    assert policy.encoder.encoder.convs[0].weight.grad.abs().sum() > 0
    assert all(p.grad is None for p in policy.encoder_target.parameters())


@pytest.mark.parametrize("readout", ["spatial_softmax", "flatten"])
def test_bf16_autocast_encoder_stays_close_to_float32_and_keeps_the_map_crop_identity(readout):
    # bf16 also runs the convs channels-last: the readout must still see the maps in (C, H, W) order
    torch.manual_seed(0)
    plain = CameraEncoder(CurlConfig(readout=readout, **TINY))
    fast = CameraEncoder(CurlConfig(readout=readout, autocast_bf16=True, **TINY))
    fast.load_state_dict(plain.state_dict())
    images = torch.randint(0, 256, (6, 9, 40, 40), dtype=torch.uint8)
    a, b = plain.encode_stacked(images), fast.encode_stacked(images)
    assert b.dtype == torch.float32
    assert 0 < (a - b).norm() / a.norm() < 0.05  # bf16 rounding, not another function
    for layers in (0, 2, 4):
        maps = fast.maps(images, layers)
        assert maps.is_contiguous()  # the replay buffer stores these as they come
        torch.testing.assert_close(fast.encode_maps(maps, layers), b, rtol=0, atol=0)
    fast(
        dict(zip([f"observation.images.{c}" for c in CAMERAS], images.split(3, dim=1), strict=True))
    ).sum().backward()
    assert fast.encoder.convs[0].weight.grad.dtype == torch.float32


def test_anchor_frozen_encoder_keeps_the_anchors_targets_when_the_encoder_moves(tmp_path):
    policy = pixel_policy(tmp_path, anchor_frozen_encoder=True, policy_delay=1, offline_steps=10)
    plain = pixel_policy(tmp_path / "plain", policy_delay=1, offline_steps=10)
    assert plain.encoder_offline is None and plain.feature_batch(replay_batch(plain), 20).offline_obs is None
    b = replay_batch(policy)
    b.is_demo[:] = False  # online transitions: the BC target is the anchor's action
    offline_encoder = {k: v.clone() for k, v in policy.encoder.state_dict().items()}
    with torch.no_grad():
        policy.encoder.encoder.fc.weight.mul_(0.5)  # the critic moved the encoder during the offline phase

    def anchor_target(policy=policy):
        with torch.no_grad():
            features = policy.feature_batch(b, 20)  # what the anchor reads: the frozen encoder's features
            return policy.anchor_action(features, features.obs)

    target = anchor_target()  # the first online use freezes the current actor and encoder
    assert policy.anchor_set
    for k, v in policy.encoder_offline.state_dict().items():
        torch.testing.assert_close(v, policy.encoder.state_dict()[k])
    assert not torch.equal(policy.encoder_offline.encoder.fc.weight, offline_encoder["encoder.fc.weight"])
    optimizer = policy.make_optimizer()
    for _ in range(5):  # online updates train the encoder through the critic ...
        loss, _ = policy.rl_loss(b, t=20)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        policy.update()
    assert not torch.equal(policy.encoder.encoder.fc.weight, policy.encoder_offline.encoder.fc.weight)
    torch.testing.assert_close(anchor_target(), target)  # ... and the anchor's targets stay
    # the BC term measures the actor against exactly those targets
    torch.manual_seed(3)
    obs, _ = policy.replay_observations(b)
    expected = ((policy.actor(obs) - target) ** 2).mean()
    torch.manual_seed(3)
    _, info = policy.rl_loss(b, t=20)
    assert info["bc_mse"] == pytest.approx(expected.item(), rel=1e-5)
    # saved with the policy; a checkpoint without the copy (written with the option off) still loads
    policy.save_pretrained(tmp_path / "saved")
    loaded = O2OTD3Policy.from_pretrained(tmp_path / "saved")
    torch.testing.assert_close(anchor_target(loaded), target)
    plain.save_pretrained(tmp_path / "plain_saved")
    config = O2OTD3Config.from_pretrained(tmp_path / "plain_saved")
    config.anchor_frozen_encoder = True
    branched = O2OTD3Policy.from_pretrained(tmp_path / "plain_saved", config=config)
    for k, v in branched.encoder_offline.state_dict().items():
        torch.testing.assert_close(v, plain.encoder.state_dict()[k])


def test_with_ibrl_the_frozen_encoder_is_what_the_bc_actor_reads_when_acting_and_in_td_targets(tmp_path):
    # best_of_actors + anchor_frozen_encoder: IBRL's second actor is the anchor, so it reads the frozen
    # end-of-offline encoder wherever it acts, not only in the anchor's loss
    policy = pixel_policy(
        tmp_path, anchor_frozen_encoder=True, best_of_actors=True, policy_delay=1, offline_steps=10
    )
    g = torch.Generator().manual_seed(1)
    images = {k: torch.randint(0, 256, (4, 3, 40, 40), generator=g, dtype=torch.uint8)
              for k in policy.config.camera_keys}  # fmt: skip
    batch = {**images, "observation.state": torch.randn(4, 10, generator=g)}
    assert policy.offline_actor_features(batch) is None  # offline: one actor, one encoder
    assert policy.frame_cache_encoder() is None  # (nothing frozen to keep yet)
    policy.explore_batch(batch, t=20, rng=np.random.default_rng(0))  # the first online step freezes both
    assert policy.anchor_set and policy.offline_actor_reads_frozen_encoder
    frozen = policy.offline_actor_features(batch)
    bc_action = policy.actor_offline(policy.actor_input(frozen))
    with torch.no_grad():
        policy.encoder.encoder.fc.weight.mul_(0.5)  # online fine-tuning moves the encoder ...
    torch.testing.assert_close(policy.offline_actor_features(batch), frozen)  # ... not the BC actor's input
    features = policy.observation_features(batch, actor_only=True)
    torch.testing.assert_close(
        policy.select_action(batch), policy.better_of(features, policy.actor(features), bc_action)
    )
    # the TD target bootstraps the BC actor on the frozen encoder's next-state features
    b = replay_batch(policy)
    seen = []
    td3_loss = policy.td3_loss

    def spy(feature_batch, *args, **kwargs):
        seen.append(feature_batch.offline_next_obs)
        return td3_loss(feature_batch, *args, **kwargs)

    policy.td3_loss = spy
    policy.rl_loss(b, t=20)
    torch.testing.assert_close(seen[0], policy.frozen_replay_features(b.next_frames, b.next_obs))
    # the frozen encoder's image features, kept per frame by the buffer, stand in for running it per update
    encode = policy.frame_cache_encoder()
    cached = dataclasses.replace(b, obs_cached=encode(b.obs_frames), next_cached=encode(b.next_frames))
    fresh, kept = policy.feature_batch(b, 20), policy.feature_batch(cached, 20)
    torch.testing.assert_close(kept.offline_obs, fresh.offline_obs)
    torch.testing.assert_close(kept.offline_next_obs, fresh.offline_next_obs)
    zeros = dataclasses.replace(cached, obs_cached=torch.zeros_like(cached.obs_cached))  # read, not rerun:
    assert not torch.allclose(policy.feature_batch(zeros, 20).offline_obs, fresh.offline_obs)
    # without the option the BC actor reads the policy's own (fine-tuned) features everywhere
    plain = pixel_policy(tmp_path / "plain", best_of_actors=True, policy_delay=1, offline_steps=10)
    plain.explore_batch(batch, t=20, rng=np.random.default_rng(0))
    assert plain.offline_actor_features(batch) is None and plain.frame_cache_encoder() is None


def assert_encoder_learns(policy, learns_at: dict[int, bool]) -> None:
    """One rl_loss backward per schedule time t: the encoder gets gradients exactly where learns_at[t] says,
    the critics at every t."""
    b = replay_batch(policy)
    for t, learns in learns_at.items():
        policy.zero_grad(set_to_none=True)
        loss, _ = policy.rl_loss(b, t=t)
        loss.backward()
        grads = [p.grad for p in policy.encoder.parameters() if p.requires_grad]
        assert grads and all((g is not None) == learns for g in grads), t
        assert all(p.grad is not None for p in policy.critic.parameters()), t


def test_finetune_encoder_online_false_stops_the_encoders_training_at_the_end_of_offline(tmp_path):
    policy = pixel_policy(tmp_path, trials=O2OTrials(finetune_encoder_online=False), offline_steps=10)
    assert_encoder_learns(policy, {10: True, 11: False})  # the last offline update, the first online one


def test_freeze_encoder_in_transition_stops_the_encoders_training_only_while_bc_fades(tmp_path):
    trials = O2OTrials(freeze_encoder_in_transition=True)
    policy = pixel_policy(tmp_path, trials=trials, offline_steps=10, transition_steps=4)
    # the last offline update, the transition (bc_weight 0.75 ... 0.25), then bc_weight 0 and after
    assert_encoder_learns(policy, {10: True, 11: False, 13: False, 14: True, 20: True})


def test_the_crops_of_a_stored_frame_are_independent_crops_encoded_in_one_call(tmp_path):
    # frozen features (no fine-tuning): the buffer keeps K crops' features per frame, drawn in one batch
    from lerobot_o2o.rl.observations import Featurizer

    policy = pixel_policy(tmp_path, finetune_encoder=False)
    config = policy.config
    featurizer = Featurizer(policy, preprocessor=None, num_crops=3, seed=0)
    frame = {k: torch.randint(0, 256, (1, 3, 40, 40), dtype=torch.uint8) for k in config.camera_keys}
    batch = {k: v.expand(2, -1, -1, -1) for k, v in frame.items()} | {"observation.state": torch.zeros(2, 10)}
    features, _, stored = featurizer.frames(batch)  # the same frame twice, 3 crops each
    assert features.shape == (2, 3, 8) and stored is None
    # every stored feature is the encoder's output on one of the frame's 9 x 9 crops, and no two share one
    stacked = torch.cat([frame[f"observation.images.{c}"] for c in CAMERAS], dim=1).float() / 255
    with torch.no_grad():
        every_crop = torch.stack(
            [
                policy.encoder.encoder(stacked[..., y : y + 32, x : x + 32])[0]
                for y in range(9)
                for x in range(9)
            ]
        )
    distance = torch.cdist(torch.from_numpy(features.reshape(6, 8)).float(), every_crop)
    nearest = distance.min(dim=1)
    assert nearest.values.max() < 1e-2  # (float16 storage)
    assert len(set(nearest.indices.tolist())) == 6


def test_goal_vector_gives_the_networks_the_goal_and_never_the_block(tmp_path):
    # Push's environment_state: block xyz (0:3), goal xyz (3:6), the block's motion (6:15)
    policy = pixel_policy(
        tmp_path, environment_state=15, goal_vector=True, relative_positions=True, her_ratio=0.8
    )
    state_input = policy.state_input
    assert policy.config.state_keys == ["observation.state", "observation.environment_state"]
    assert state_input.raw_dim == 25  # what the buffer stores: all of it, the block for HER's achieved goal
    assert state_input.dim == 10 + 3 + 3  # robot, goal, goal - gripper: no block, no goal - block
    assert policy.actor_obs_dim == policy.obs_dim  # the goal is a command, not privileged
    raw = torch.randn(8, 25)
    state_input.fit(raw)
    moved_block = raw.clone()
    moved_block[:, [10, 11, 12, *range(16, 25)]] += 1.0
    torch.testing.assert_close(state_input(moved_block), state_input(raw), rtol=0, atol=0)
    moved_goal = raw.clone()
    moved_goal[:, 13:16] += 0.1
    assert not torch.allclose(state_input(moved_goal), state_input(raw))
    # built from a dataset's statistics (as lerobot-train builds it): the same columns
    stats = {
        "observation.state": {"mean": np.arange(10.0), "std": np.ones(10)},
        "observation.environment_state": {"mean": np.arange(10.0, 25.0), "std": np.ones(15)},
    }
    from_stats = O2OTD3Policy(policy.config, dataset_stats=stats).state_input
    torch.testing.assert_close(from_stats.mean[:13], torch.tensor([*range(10), 13.0, 14.0, 15.0]))
    assert from_stats.mean.shape == (16,)
    with pytest.raises(ValueError, match=r"or give them the goal as a vector \(goal_vector=true\)"):
        pixel_policy(tmp_path / "no_goal", environment_state=15, her_ratio=0.8)
    with pytest.raises(ValueError, match="goal_vector is for pixel policies"):
        O2OTD3Config(goal_vector=True)
    with pytest.raises(ValueError, match="goal_vector gives the policy the goal alone"):
        pixel_policy(tmp_path / "both", environment_state=15, goal_vector=True, privileged_critic=True)
