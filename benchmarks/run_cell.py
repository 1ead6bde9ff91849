"""Run one benchmark cell (task x method x seed) and copy its results into benchmarks/results/.

    python benchmarks/run_cell.py --task reach --method o2o --seed 0 --obs state
    python benchmarks/run_cell.py --task pick_and_place --method ferm --seed 0 --obs pixels --online_steps 20000
    python benchmarks/run_cell.py --task reach --method o2o --seed 0 --obs pixels --online_steps 16000 --extend

Methods are o2o_demo_rl (the shipped recipe, configs/recipes/), configs/paper/methods/*.json and
configs/trials/*.json; a killed cell resumes from its checkpoint when the same command runs again; ``--extend`` continues a finished cell to a larger ``--online_steps``. Any further ``--key=value``
goes to lerobot-o2o-train (e.g. ``--policy.device=cuda``).
"""

import argparse
import logging
import os
import signal
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    os.chdir(ROOT)  # the task configs' paths (datasets/, outputs/encoders/) are relative to the repo
    sys.path.insert(0, str(ROOT))
    import lerobot_policy_o2o  # noqa: F401  (registers the policy and env types)
    from lerobot_o2o.bench.cells import methods, run_cell
    from lerobot_o2o.errors import O2OError

    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--task", required=True, choices=["reach", "push", "pick_and_place"])
    parser.add_argument("--method", required=True, choices=methods())
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--obs", choices=["state", "pixels"], default="state")
    parser.add_argument(
        "--online_steps", type=int, default=None, help="cut the budget (default: the config's)"
    )
    parser.add_argument(
        "--extend", action="store_true", help="continue a finished cell to the larger --online_steps"
    )
    args, extra = parser.parse_known_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    # a killed cell (SIGTERM) unwinds, so it releases its lock; it resumes from its last checkpoint
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))
    try:
        out = run_cell(
            args.task,
            args.method,
            args.seed,
            args.obs,
            args.online_steps,
            extra_args=extra,
            extend=args.extend,
        )
    except O2OError as error:
        sys.exit(f"run_cell.py: error: {error}")
    print(f"results: {out}")


if __name__ == "__main__":
    main()
