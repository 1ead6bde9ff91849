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


# Data flows one way: scripts -> bench -> lerobot_rl -> rl -> policies -> encoders -> data -> envs (utils and errors
# are below everything). A module imports only from its own layer or the layers after it.
LAYERS = [
    "scripts",
    "bench",
    "lerobot_rl",
    "rl",
    "policies",
    "encoders",
    "data",
    "experts",
    "envs",
    "utils",
    "errors",
]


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


def test_the_trainer_reads_on_one_page_and_test_files_stay_short():
    # the loop, top to bottom: its config, building, demos, evaluations and checkpoints live beside it
    trainer = ROOT / "lerobot_o2o" / "rl" / "trainer.py"
    assert len(trainer.read_text().splitlines()) <= 300, "rl/trainer.py: keep the loop on one page"
    long = [p.name for p in (ROOT / "tests").glob("*.py") if len(p.read_text().splitlines()) > 700]
    assert not long, f"split these test files by subject (<= 700 lines): {long}"


def test_make_has_a_fast_lane_of_the_tests_not_marked_slow():
    makefile = (ROOT / "Makefile").read_text()
    assert "\ntest-fast:" in makefile and '-m "not slow"' in makefile


def test_modules_stay_short_and_the_policies_functions_fit_a_screen():
    import ast

    package = ROOT / "lerobot_o2o"
    long = [str(p.relative_to(ROOT)) for p in package.rglob("*.py") if len(p.read_text().splitlines()) > 450]
    assert not long, f"split these modules (<= 450 lines): {long}"
    too_long = []
    for path in (package / "policies").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                lines = node.end_lineno - node.lineno + 1
                if lines > 60:
                    too_long.append(f"{path.relative_to(ROOT)}:{node.name} ({lines} lines)")
    assert not too_long, f"keep the policies' functions <= 60 lines: {too_long}"


def test_the_td3_bc_loss_is_a_small_diff_and_the_config_stays_lean():
    import dataclasses
    import inspect

    from lerobot_o2o.policies.feature_config import FeaturePolicyConfig
    from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config
    from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy

    loss = inspect.getsource(O2OTD3Policy.td3_loss)
    assert len(loss.splitlines()) <= 50, "td3_loss: TD3+BC with f(t), the rest in its own functions"
    assert list(inspect.signature(O2OTD3Policy.td3_loss).parameters) == ["self", "b", "t", "update_actor"]
    shared = {f.name for f in dataclasses.fields(FeaturePolicyConfig)}
    own = [f.name for f in dataclasses.fields(O2OTD3Config) if f.name not in shared]
    assert len(own) <= 28, f"O2OTD3Config declares {len(own)} fields: experimental switches go to trials"


def test_each_policy_config_field_says_what_and_why_in_two_lines_at_most():
    import ast

    long = []
    for rel in (
        "policies/feature_config.py",
        "policies/o2o_td3/configuration_o2o_td3.py",
        "policies/ferm_sac/configuration_ferm_sac.py",
    ):
        path = ROOT / "lerobot_o2o" / rel
        lines = path.read_text().splitlines()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef):
                for field in (n for n in node.body if isinstance(n, ast.AnnAssign)):
                    above, i = 0, field.lineno - 2
                    while (
                        i >= 0
                        and lines[i].strip().startswith("#")
                        and not lines[i].strip().startswith("# --")
                    ):
                        above, i = above + 1, i - 1
                    if above > 2:
                        long.append(f"{rel}:{field.target.id} ({above} comment lines)")
    assert not long, f"the measurements belong in docs/, not in field comments: {long}"
