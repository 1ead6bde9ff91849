"""Start-up costs the test suite and every run pay: a child process's start (spawn against the fork
server), a draccus parse (draccus' field-help lookup against the indexed one), and a policy's action on 1
and 2 torch threads. Prints seconds; numbers depend on what else runs on the cores.

    MUJOCO_GL=egl python experiments/startup_costs.py
"""

import functools
import multiprocessing as mp
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def child_start(method: str, repeats: int = 3) -> list[float]:
    """A Reach evaluation process's start and its first episode, ``repeats`` times in one process."""
    import lerobot_o2o.rl.child_process as cp
    from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy
    from lerobot_o2o.rl.eval_process import EvalProcess
    from lerobot_o2o.rl.evaluate import make_policy_env

    if method == "spawn":
        cp.context = lambda: mp.get_context("spawn")
    policy = O2OTD3Policy.from_pretrained(ROOT / "models" / "reach_state")
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        process = EvalProcess(
            functools.partial(make_policy_env, "reach", policy.config), 1, policy.config, None
        )
        process.submit("start", policy.state_dict(), episodes=1, seed=0)
        process.wait()
        times.append(time.perf_counter() - start)
        process.close()
    return times


def parses() -> dict[str, float]:
    import draccus
    from draccus.wrappers import docstring

    import lerobot_policy_o2o  # noqa: F401  (registers the configs; installs the indexed lookup)
    from lerobot_o2o.rl.config import TrainConfig
    from lerobot_o2o.utils import field_help

    out = {}
    for name, lookup in (
        ("draccus", field_help.DRACCUS_LOOKUP),
        ("indexed", field_help.get_attribute_docstring),
    ):
        docstring.get_attribute_docstring = lookup
        draccus.parse(TrainConfig, args=[])  # (the index, built once per process)
        start = time.perf_counter()
        draccus.parse(TrainConfig, args=[])
        out[name] = time.perf_counter() - start
    return out


def action_ms(threads: int, repeats: int = 200) -> float:
    import torch

    from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy

    torch.set_num_threads(threads)
    policy = O2OTD3Policy.from_pretrained(ROOT / "models" / "reach_state").eval()
    batch = {k: torch.zeros(1, *v.shape) for k, v in policy.config.input_features.items()}
    with torch.no_grad():
        start = time.perf_counter()
        for _ in range(repeats):
            policy.reset()
            policy.select_action(batch)
    return (time.perf_counter() - start) / repeats * 1000


def main() -> None:
    which = sys.argv[1:] or ["children", "parse", "threads"]
    if "children" in which:
        for method in ("spawn", "forkserver"):
            print(
                f"child start + 1 Reach episode, {method}: "
                + ", ".join(f"{t:.1f} s" for t in child_start(method))
            )
    if "parse" in which:
        print("TrainConfig parse: " + ", ".join(f"{k} {v:.2f} s" for k, v in parses().items()))
    if "threads" in which:
        print(
            f"select_action (shipped Reach): 2 threads {action_ms(2):.1f} ms, 1 thread {action_ms(1):.1f} ms"
        )


if __name__ == "__main__":
    main()
