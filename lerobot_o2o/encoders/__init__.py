"""CURL image encoders: the model, its contrastive pretraining, the frozen-feature API and a linear probe.

Import graph (one way): ``features`` / ``pretrain`` -> ``checkpoint`` -> ``model`` -> ``views``, ``augment``,
``config``; ``dataset`` reads LeRobot datasets (LeRobot imported lazily); ``probe`` is numpy only.
"""

from lerobot_o2o.encoders.config import CurlConfig
from lerobot_o2o.encoders.features import FrozenEncoder
from lerobot_o2o.encoders.model import CameraEncoder, CurlModel, PixelEncoder

__all__ = ["CameraEncoder", "CurlConfig", "CurlModel", "FrozenEncoder", "PixelEncoder"]
