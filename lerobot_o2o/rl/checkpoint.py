"""Checkpoints of ``lerobot-o2o-train``: writing and reading them, and checking a resumed, extended or
branched run against the config its checkpoint was written with.

A checkpoint folder holds ``policy/`` (a complete LeRobot policy), ``trainer_state.pt`` (optimizer, env step,
RNG states, eval log, the resolved config, the train-stat window, the online episode in progress) and
``buffer.npz`` (the replay buffer). It is written into a hidden sibling and renamed into place, so a kill
leaves the previous checkpoint whole.
"""

from __future__ import annotations

import logging
import random
import shutil
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lerobot_o2o.errors import ConfigError, InputNotFoundError
from lerobot_o2o.utils.io import partial_path, replace_dir

log = logging.getLogger(__name__)
TRAINER_STATE = "trainer_state.pt"
BUFFER = "buffer.npz"
# fields that may differ between a run and its checkpoint: a run moved to another folder resumes there
IGNORED = {"resume", "extend", "branch_from", "output_dir"}


def write(folder: Path, state: dict[str, Any], buffer: dict[str, np.ndarray], save_policy) -> None:
    """``folder`` <- ``state`` (trainer_state.pt), ``buffer`` (buffer.npz) and ``save_policy(folder / "policy")``,
    atomically."""
    tmp = partial_path(folder)
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    save_policy(tmp / "policy")
    torch.save(state, tmp / TRAINER_STATE)
    np.savez(tmp / BUFFER, **buffer)
    replace_dir(tmp, folder)


def copy(source: Path, destination: Path) -> Path:
    """A copy of a checkpoint folder, atomically (offline_checkpoint/ from checkpoint/)."""
    tmp = partial_path(destination)
    shutil.rmtree(tmp, ignore_errors=True)
    shutil.copytree(source, tmp)
    replace_dir(tmp, destination)
    return destination


def read(folder: Path) -> dict[str, Any]:
    return torch.load(folder / TRAINER_STATE, weights_only=False)


def read_buffer(folder: Path) -> dict[str, np.ndarray]:
    with np.load(folder / BUFFER) as buffer:
        return dict(buffer)


def exists(folder: Path) -> bool:
    return (folder / TRAINER_STATE).is_file()


def checkpoint_dir(path: Path) -> Path:
    """``path`` itself or its ``checkpoint/`` folder, whichever holds a checkpoint (``--branch_from``)."""
    for ckpt in (path, path / "checkpoint"):
        if exists(ckpt):
            return ckpt
    raise InputNotFoundError(f"--branch_from {path}: no {TRAINER_STATE} there or in its checkpoint/ folder")


def check_continuation(
    ckpt: Path,
    saved: dict[str, Any],
    now: dict[str, Any],
    defaults: dict[str, Any],
    env_steps: int,
    *,
    branching: bool,
    extend: bool,
) -> dict[str, list[Any]]:
    """May a run with resolved config ``now`` continue the checkpoint ``ckpt`` written with ``saved`` at
    ``env_steps``? Returns the changed fields ({dotted field: [then, now]}); raises ConfigError otherwise.

    A resume allows no change, ``--extend`` a larger ``online_steps``, a branch any change (the weights
    and the buffer must still fit). A checkpoint older than some fields is read with them at today's
    defaults, and says so."""
    assumed = missing_fields(saved, defaults)
    if assumed:  # the explicit migration of an older checkpoint: said, not silent
        log.warning(
            "%s was written before the config fields %s existed: they are taken at today's defaults",
            ckpt,
            ", ".join(assumed),
        )
    removed = missing_fields(defaults, saved)  # fields the code no longer has
    if removed:
        log.warning("%s has config fields the code no longer has, ignored: %s", ckpt, ", ".join(removed))
        saved = _without(saved, removed)
    then, now = current_defaults(saved, defaults), current_defaults(now, defaults)
    diff = {k: v for k, v in changed_fields(then, now).items() if k.split(".")[0] not in IGNORED}
    online_steps = now["online_steps"]
    if branching:
        if online_steps <= env_steps:
            raise ConfigError(
                f"--branch_from {ckpt} is at online step {env_steps}: pass --online_steps above it "
                f"(got {online_steps})"
            )
        log.info("branching from %s at env step %d; changed: %s", ckpt, env_steps, diff or "none")
        return diff
    changed = sorted(diff)
    if extend and "online_steps" in changed:
        if online_steps <= env_steps:
            raise ConfigError(
                f"--extend grows the budget: {ckpt.parent} has run {env_steps} online steps already, so "
                f"pass --online_steps above that (got {online_steps})"
            )
        changed.remove("online_steps")
        log.info("extending %s: %d -> %d online steps", ckpt, then["online_steps"], online_steps)
    if changed:
        raise ConfigError(
            f"cannot resume {ckpt.parent}: the config changed ({', '.join(changed)}); "
            "resume with the same config, or start a new --output_dir"
        )
    return diff


def rng_state(np_rng: np.random.Generator) -> dict[str, Any]:
    return {"python": random.getstate(), "numpy": np_rng.bit_generator.state, "torch": torch.get_rng_state()}


def set_rng_state(np_rng: np.random.Generator, state: dict[str, Any]) -> None:
    random.setstate(state["python"])
    np_rng.bit_generator.state = state["numpy"]
    torch.set_rng_state(state["torch"])


def current_defaults(config: dict[str, Any], defaults: dict[str, Any]) -> dict[str, Any]:
    """``config`` completed with today's defaults, so a checkpoint written before a field existed still
    resumes (the field was, in effect, at its default): keys missing from it (at any depth) are taken from
    ``defaults`` (a default config), and its encoder config is completed by today's ``CurlConfig``."""
    out = fill_missing(config, defaults)
    encoder = out.get("policy", {}).get("encoder_config")
    if encoder is not None:
        from lerobot_o2o.encoders import CurlConfig

        out["policy"] = {**out["policy"], "encoder_config": asdict(CurlConfig.from_dict(encoder))}
    return out


def changed_fields(then: dict[str, Any], now: dict[str, Any], prefix: str = "") -> dict[str, list[Any]]:
    """{dotted field: [then, now]} for every leaf that differs (e.g. ``policy.lr``)."""
    out: dict[str, list[Any]] = {}
    for key in dict.fromkeys([*then, *now]):
        a, b = then.get(key), now.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            out |= changed_fields(a, b, f"{prefix}{key}.")
        elif a != b:
            out[f"{prefix}{key}"] = [a, b]
    return out


# dict-valued fields whose keys are data (feature names, an encoder's own config), not config fields
FREE_FORM = frozenset({"encoder_config", "input_features", "output_features", "normalization_mapping"})


def missing_fields(config: dict[str, Any], defaults: dict[str, Any], prefix: str = "") -> list[str]:
    """The dotted fields of ``defaults`` that ``config`` lacks (a checkpoint older than those fields)."""
    out = []
    for key, default in defaults.items():
        if key not in config:
            out.append(f"{prefix}{key}")
        elif isinstance(default, dict) and isinstance(config[key], dict) and key not in FREE_FORM:
            out += missing_fields(config[key], default, f"{prefix}{key}.")
    return out


def fill_missing(config: dict[str, Any], defaults: dict[str, Any]) -> dict[str, Any]:
    out = {k: v for k, v in defaults.items() if k not in config}
    for key, value in config.items():
        default = defaults.get(key)
        both_dicts = isinstance(value, dict) and isinstance(default, dict)
        out[key] = fill_missing(value, default) if both_dicts else value
    return out


def _without(config: dict[str, Any], dotted: list[str]) -> dict[str, Any]:
    """``config`` without the dotted fields ``dotted``."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in config.items()}
    for name in dotted:
        *parents, leaf = name.split(".")
        node = out
        for parent in parents:
            node[parent] = dict(node[parent])
            node = node[parent]
        node.pop(leaf, None)
    return out
