"""The code base stays ruff-clean (lint and format), so style never drifts between contributors."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RUFF = Path(sys.executable).parent / "ruff"


@pytest.mark.skipif(not RUFF.exists(), reason="ruff is a dev extra: pip install -e .[dev]")
@pytest.mark.parametrize("command", [["check", "."], ["format", "--check", "."]])
def test_ruff(command):
    proc = subprocess.run([str(RUFF), *command], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr


# Data flows one way: scripts -> bench -> rl -> policies -> encoders -> data -> envs (utils and errors
# are below everything). A module imports only from its own layer or the layers after it.
LAYERS = ["scripts", "bench", "rl", "policies", "encoders", "data", "experts", "envs", "utils", "errors"]


def test_imports_flow_one_way():
    import ast

    package = ROOT / "lerobot_o2o"
    wrong = []
    for path in package.rglob("*.py"):
        layer = path.relative_to(package).parts[0].removesuffix(".py")
        if layer not in LAYERS:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("lerobot_o2o."):
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names if a.name.startswith("lerobot_o2o.")]
            for name in names:
                target = name.split(".")[1]
                if target in LAYERS and LAYERS.index(target) < LAYERS.index(layer):
                    wrong.append(f"{path.relative_to(ROOT)} imports {name}")
    assert not wrong, "\n".join(wrong)
