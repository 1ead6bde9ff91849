"""Test-suite setup: no test may reach the real Hugging Face Hub or write to the user's caches.

`huggingface_hub` and LeRobot read their settings (`HF_ENDPOINT`, `HF_HOME`, `HF_LEROBOT_HOME`, ...) once, when
they are first imported, so this module sets them at import time: pytest imports a conftest before the test
modules that would import those libraries. The local Hub itself (`tests/hub_server.py`) only starts when a test
asks for the `local_hub` fixture.
"""

import atexit
import os
import shutil
import socket
import sys
import tempfile
from pathlib import Path

import pytest


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


# Too late if they are already imported: they would keep the real endpoint and caches.
if "huggingface_hub" in sys.modules or "lerobot" in sys.modules:
    raise RuntimeError("huggingface_hub/lerobot were imported before tests/conftest.py could isolate them")

SESSION_DIR = Path(tempfile.mkdtemp(prefix="lerobot-o2o-tests-"))
atexit.register(shutil.rmtree, SESSION_DIR, ignore_errors=True)
HUB_PORT = _free_port()  # chosen now because the endpoint is read at import; the server binds it lazily

os.environ.update(
    HF_ENDPOINT=f"http://127.0.0.1:{HUB_PORT}",
    HF_TOKEN="hf_local_test_token",  # any token: the local hub accepts all, and the client wants one to write
    HF_HOME=str(SESSION_DIR / "hf_home"),  # the client's cache and stored token
    HF_LEROBOT_HOME=str(SESSION_DIR / "lerobot_home"),  # LeRobot's local datasets and its snapshot cache
    HF_HUB_DISABLE_XET="1",  # from 1.20 the client uploads via Xet when it can; the local hub speaks LFS only
    HF_HUB_DISABLE_TELEMETRY="1",
    HF_HUB_DISABLE_PROGRESS_BARS="1",
)
os.environ.pop("HF_HUB_OFFLINE", None)  # offline mode blocks every request, localhost included
os.environ["NO_PROXY"] = ",".join(filter(None, [os.environ.get("NO_PROXY"), "127.0.0.1", "localhost"]))
os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering for the env tests
# Two pytest workers share two cores: a second torch thread in a process only spin-waits on the other
# worker's process (lerobot_o2o/utils/threads.py). Subprocesses (lerobot-eval, lerobot-train, the learner)
# inherit it, and the trainer's torch_threads 0 (auto) takes it; a test that sets torch_threads keeps its own.
os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture(scope="session")
def local_hub():
    """A `LocalHub` on `HF_ENDPOINT`, shared by the test session; the client's hard-coded huggingface.co URLs
    (`RepoCard.validate()` posts to https://huggingface.co/api/validate-yaml) are rerouted to it."""
    import httpx

    # tests/ has no __init__.py, so pytest puts it on sys.path: hub_server imports as a top-level module.
    from hub_server import LocalHub
    from huggingface_hub import set_client_factory
    from huggingface_hub.utils._http import default_client_factory

    hub = LocalHub(port=HUB_PORT).start()

    def reroute_to_local_hub(request: httpx.Request) -> None:
        if request.url.host == "huggingface.co":
            request.url = request.url.copy_with(scheme="http", host=hub.host, port=hub.port)
            request.headers["Host"] = f"{hub.host}:{hub.port}"

    def client_factory() -> httpx.Client:
        client = default_client_factory()  # keeps the client's own hooks (offline check, request ids)
        client.event_hooks["request"].insert(0, reroute_to_local_hub)
        return client

    set_client_factory(client_factory)
    yield hub
    set_client_factory(default_client_factory)
    hub.stop()


TINY_FEATURES = {
    "observation.images.global": {
        "dtype": "image",
        "shape": (16, 16, 3),
        "names": ["height", "width", "channels"],
    },
    "observation.state": {"dtype": "float32", "shape": (10,), "names": None},
    "action": {"dtype": "float32", "shape": (4,), "names": None},
    "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
    "next.done": {"dtype": "bool", "shape": (1,), "names": None},
}


def create_tiny_lerobot_dataset(root: Path, repo_id: str = "o2o-tests/tiny", num_episodes: int = 2) -> Path:
    """A real, finalized LeRobot v3 dataset in `root` (which must not exist): episodes of 5 random frames."""
    import numpy as np
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset.create(
        repo_id, fps=10, features=TINY_FEATURES, root=root, use_videos=False, video_backend="pyav"
    )
    rng = np.random.default_rng(num_episodes)
    for _ in range(num_episodes):
        for step in range(5):
            frame = {
                "observation.images.global": rng.integers(0, 256, (16, 16, 3), dtype=np.uint8),
                "observation.state": rng.standard_normal(10).astype(np.float32),
                "action": rng.uniform(-1, 1, 4).astype(np.float32),
                "next.reward": np.array([rng.random()], dtype=np.float32),
                "next.done": np.array([step == 4]),
                "task": "reach",
            }
            dataset.add_frame(frame)
        dataset.save_episode()
    dataset.finalize()
    return root


@pytest.fixture
def tiny_lerobot_dataset(tmp_path):
    """A tiny LeRobot v3 dataset on disk (2 episodes x 5 frames, one image feature). Returns (repo_id, root)."""
    repo_id = "o2o-tests/tiny"
    return repo_id, create_tiny_lerobot_dataset(tmp_path / "tiny", repo_id)


@pytest.fixture
def make_tiny_lerobot_dataset(tmp_path):
    """`make(name, num_episodes)` -> the root of a new tiny dataset under tmp_path, for tests that need several."""
    return lambda name, num_episodes=2: create_tiny_lerobot_dataset(
        tmp_path / name, num_episodes=num_episodes
    )


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory):
    """One small Reach run (trainer_helpers.small_config), shared read-only by the trainer, child-process and
    LeRobot-CLI tests: copy it before changing it."""
    from trainer_helpers import small_config

    from lerobot_o2o.rl.trainer import train

    return train(small_config(tmp_path_factory.mktemp("smoke") / "run"))


def pytest_collection_modifyitems(config, items):
    # The slow tests first (a stable sort: each group keeps its order): the two xdist workers then start on
    # the long ones side by side and the many short ones even out the end, where one long test would
    # otherwise run alone on one worker while the other sits idle.
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
