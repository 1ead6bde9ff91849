"""The Reach (state) hand-over sweep as a Markdown table, from the committed runs' logs.

Each run folder in ``benchmarks/results/reach/handover_sweep/`` holds a ``lerobot-o2o-train`` run's eval log
(every 500 env steps) and its resolved ``train_config.json``; a run is reproduced with

    lerobot-o2o-train --config_path=configs/paper/tasks/reach_state.json --eval.every=500 --seed=<k> \\
      --output_dir=outputs/exp/<name> --policy.alpha=<a> --policy.anchor_offline_actor=<..> \\
      --policy.random_action_prob=<p> --policy.trials.conservative_weight=<c> --policy.exploration_noise=<s>

(the values are the table's columns). ``python experiments/handover_table.py`` rewrites the table in that
folder's README between its markers.
"""

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ROOT / "benchmarks" / "results" / "reach" / "handover_sweep"
START, END = "<!-- sweep-table:start -->", "<!-- sweep-table:end -->"


def conservative(policy: dict) -> float:
    """The CQL weight of a run's resolved policy config (a flat field in runs before O2OTrials)."""
    return policy.get("trials", {}).get("conservative_weight", policy.get("conservative_weight", 0.0))


def row(run: Path) -> tuple[tuple, str]:
    from lerobot_o2o.bench.metrics import cell_metrics, read_eval_log

    cfg = json.loads((run / "train_config.json").read_text())
    p = cfg["policy"]
    evals = read_eval_log(run / "eval.jsonl")
    m = cell_metrics(evals)  # end of offline, lowest in the transition, final: the benchmark's definitions
    s = {int(r["env_step"]): 100 * r["success"] for r in evals}
    trans = p["transition_steps"]
    after = [v for k, v in s.items() if k >= trans]
    back = next((k for k, v in sorted(s.items()) if k > trans and v >= 90), None)
    key = (
        p["alpha"],
        p.get("anchor_offline_actor", False),
        p.get("random_action_prob", 0.0),
        conservative(p),
        p["exploration_noise"],
        cfg["seed"],
    )
    cells = [
        run.name,
        f"{p['alpha']:g}",
        "yes" if p.get("anchor_offline_actor") else "no",
        f"{p.get('random_action_prob', 0.0):g}",
        f"{conservative(p):g}",
        f"{p['exploration_noise']:g}",
        str(cfg["seed"]),
        f"{100 * m.offline_end_success:.0f}",
        f"{100 * m.lowest_in_transition:.0f}",
        f"{s[trans]:.0f}" if trans in s else "–",
        f"{min(after):.0f}" if after else "–",
        f"{back / 1000:g}k" if back else ("never" if after else "–"),
        f"{100 * m.final_success:.0f}" if after else f"stopped at {m.online_steps / 1000:g}k",
    ]
    return key, "| " + " | ".join(cells) + " |"


def main() -> None:
    sys.path.insert(0, str(ROOT))
    runs = sorted(d for d in SWEEP.iterdir() if (d / "eval.jsonl").exists())
    lines = [
        "| run | α | anchor | random actions | CQL weight | noise σ | seed | end of offline | lowest in "
        "transition (500–4500) | at 5000 (f = 0) | lowest from 5000 | back to ≥ 90% after 5000 | final |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        *[r for _, r in sorted(row(d) for d in runs)],
    ]
    table = "\n".join(lines)
    readme = SWEEP / "README.md"
    text = readme.read_text()
    head, rest = text.split(START)
    _, tail = rest.split(END)
    readme.write_text(f"{head}{START}\n{table}\n{END}{tail}")
    print(table)


if __name__ == "__main__":
    sys.exit(main())
