"""One-line errors for a policy folder that cannot work: damaged or mismatched weights, or an env whose
observations are not the ones the policy was trained on.

LeRobot loads weights with ``strict=False`` (a tensor missing from the file would keep its random
initialisation, logged and forgotten) and lets a truncated file or a shape mismatch surface as a long
traceback, under ``lerobot-eval`` too. These checks name the file, or the input, and what differs.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

from torch import Tensor, nn

from lerobot_o2o.errors import ConfigError, WeightsMismatchError

_SIZE_MISMATCH = re.compile(
    r"size mismatch for (\S+): copying a param with shape torch\.Size\(\[(.*?)\]\) from checkpoint, "
    r"the shape in current model is torch\.Size\(\[(.*?)\]\)"
)


def load_weights(model: nn.Module, model_file: str | Path, device: str) -> nn.Module:
    """``model_file``'s tensors into ``model``, every tensor and shape matching its ``config.json``."""
    from safetensors import SafetensorError
    from safetensors.torch import load_model

    fix = (
        "use a policy folder written whole by save_pretrained (lerobot-o2o-train's policy/), or copy it again"
    )
    try:
        missing, unexpected = load_model(model, str(model_file), strict=False, device=device)
        missing, unexpected = sorted(missing), sorted(unexpected)
    except (SafetensorError, OSError) as err:
        raise ConfigError(
            f"{model_file} cannot be read ({err}): the file is truncated or damaged; {fix}"
        ) from None
    except RuntimeError as err:
        sizes = _SIZE_MISMATCH.findall(str(err))
        if not sizes:
            raise
        shapes = "; ".join(
            f"{name}: ({there}) in the file, ({here}) by config.json" for name, there, here in sizes[:2]
        )
        raise WeightsMismatchError(
            f"{model_file} does not fit the policy its config.json describes ({len(sizes)} tensors differ in "
            f"shape, e.g. {shapes}): the folder mixes files of different policies; {fix}"
        ) from None
    if missing or unexpected:
        named = [
            f"missing {missing[:3]}" if missing else "",
            f"unexpected {unexpected[:3]}" if unexpected else "",
        ]
        raise WeightsMismatchError(
            f"{model_file} does not hold the tensors the policy its config.json describes has "
            f"({'; '.join(n for n in named if n)}): the folder mixes files of different policies; {fix}"
        )
    return model


def check_observation(config, batch: dict[str, Tensor], keys: list[str]) -> None:
    """The observation's ``keys`` have the shapes the policy was trained on (``config.input_features``);
    else one line naming the input and what to evaluate on instead."""
    from lerobot_o2o.envs.fetch import TASKS

    for key in keys:
        expected = tuple(config.input_features[key].shape)
        if key not in batch:
            from lerobot_o2o.envs.configs import lerobot_env_args

            flags = " ".join(lerobot_env_args(dataclasses.asdict(config)))
            raise ConfigError(
                f"the observation has no {key}, which this policy reads (it has {sorted(batch)}): evaluate it "
                f"in an env that gives it ({flags})"
            )
        found = tuple(batch[key].shape[-len(expected) :])
        if found == expected:
            continue
        if key == "observation.environment_state":
            tasks = [name for name, spec in TASKS.items() if len(spec.environment_state_names) == expected[0]]
            raise ConfigError(
                f"{key} has {found[-1]} values, this policy was trained on {expected[0]} (a {' or '.join(tasks)} "
                f"policy): evaluate it on the task it was trained for "
                f"({' or '.join(f'--env.task={t}' for t in tasks) or 'its own task'})"
            )
        if key.startswith("observation.images."):
            raise ConfigError(
                f"{key} is {'x'.join(map(str, found[-2:]))} px, this policy's encoder reads "
                f"{'x'.join(map(str, expected[-2:]))}: render the env at that size (--env.image_size={expected[-1]})"
            )
        raise ConfigError(
            f"{key} has shape {found}, this policy was trained on {expected}: evaluate it on its own task"
        )
