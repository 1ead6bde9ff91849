"""The benchmark's metrics, defined once (docs/benchmarks.md, "Benchmark metrics").

Every count is of **online env steps** (the ``env_step`` column of ``eval.jsonl``; the evaluation at step 0
is the end of the offline phase, whose gradient updates are reported separately). Success is the fraction
of deterministic evaluation episodes (fixed reset seeds) that end in success at their final step.

- steps to 90%: the first evaluated online step (> 0) with success >= 90% (None: never). Step 0 is left
  out: success carried over from the offline phase is reported in the hand-over table, not as 0 steps.
- final success: the mean of the last 3 evaluations.
- steps to convergence: the first evaluated step from which every later evaluation stays within 5 points of
  the final success (None: the last evaluations themselves differ from it by more).
- the hand-over: success at the end of the offline phase (step 0), the lowest success during the transition
  (evaluations after step 0 whose logged phase is "transition", i.e. 0 < f(t) < 1; the eval at the window's
  end, f = 0, is the first "online" one) and the lowest after step 0 overall.
Over seeds: the median and the range (min-max); a seed that never got there counts as infinitely late.
"""

from __future__ import annotations

import json
import math
import statistics
from dataclasses import dataclass
from pathlib import Path
from typing import Any

THRESHOLD = 0.9  # "steps to 90% success"
CONVERGENCE_BAND = 0.05  # "within 5 points of its final value"
FINAL_EVALS = 3  # "final = mean of the last 3 evals"


@dataclass(frozen=True)
class CellMetrics:
    steps_to_90: int | None
    steps_to_convergence: int | None
    final_success: float
    online_steps: int  # the last evaluated env step (the budget the cell reached)
    offline_end_success: float | None  # the evaluation at env step 0, when there is one
    lowest_after_offline: float | None  # the lowest success of the evaluations after step 0 (the hand-over)
    lowest_in_transition: float | None = None  # ... of those logged in the "transition" phase (None: none)


def read_eval_log(path: Path) -> list[dict[str, Any]]:
    rows = [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
    return sorted(rows, key=lambda r: r["env_step"])


def cell_metrics(rows: list[dict[str, Any]]) -> CellMetrics:
    if not rows:
        raise ValueError("an eval log with no evaluations")
    steps = [int(r["env_step"]) for r in rows]
    success = [float(r["success"]) for r in rows]
    final = statistics.fmean(success[-FINAL_EVALS:])
    to_90 = next((s for s, v in zip(steps, success, strict=True) if s > 0 and v >= THRESHOLD - 1e-9), None)
    converged = None
    for i in range(len(steps) - 1, -1, -1):  # walk back while the evaluations stay in the band
        if abs(success[i] - final) > CONVERGENCE_BAND + 1e-9:
            break
        converged = steps[i]
    offline_end = next((v for s, v in zip(steps, success, strict=True) if s == 0), None)
    later = [v for s, v in zip(steps, success, strict=True) if s > 0]
    during = [float(r["success"]) for r in rows if r["env_step"] > 0 and r.get("phase") == "transition"]
    return CellMetrics(
        to_90,
        converged,
        final,
        steps[-1],
        offline_end,
        min(later) if later else None,
        min(during) if during else None,
    )


@dataclass(frozen=True)
class Summary:
    median: float
    low: float
    high: float
    n: int

    def steps(self) -> str:
        """'4.0k [3.0k-6.0k]', 'never', or the median with a range that reaches 'never'."""
        if math.isinf(self.median):
            return "never"
        text = _k(self.median)
        if self.n > 1:
            text += f" [{_k(self.low)}–{'never' if math.isinf(self.high) else _k(self.high)}]"
        return text

    def percent(self) -> str:
        text = f"{100 * self.median:.0f}"
        return text + (f" [{100 * self.low:.0f}–{100 * self.high:.0f}]" if self.n > 1 else "")


def _k(steps: float) -> str:
    return "0" if steps == 0 else f"{steps / 1000:.1f}k"


def summarize(values: list[float | None]) -> Summary:
    """Median and range over seeds; None (never) counts as +inf."""
    if not values:
        raise ValueError("no seeds to summarise")
    xs = [math.inf if v is None else float(v) for v in values]
    return Summary(statistics.median(xs), min(xs), max(xs), len(xs))
