"""Why the trainer runs torch on one thread: ms per O2O-TD3 update (MLP 256-256, batch 256) by thread count,
on an idle machine and with one other CPU-bound process running (as the renderer or another job would be).

    python experiments/torch_threads.py [--updates 50]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import subprocess
import sys


def _burn() -> None:
    while True:
        pass


def ms_per_update(threads: int, updates: int) -> float:
    # A fresh interpreter per measurement: torch's thread pool size is fixed once it has been used.
    code = f"""
import time, torch
torch.set_num_threads({threads})
from lerobot.configs import FeatureType, PolicyFeature
import lerobot_policy_o2o
from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config
from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy
from lerobot_o2o.policies.batch import Batch
cfg = O2OTD3Config(device="cpu", push_to_hub=False,
    input_features={{"observation.state": PolicyFeature(FeatureType.STATE, (16,))}},
    output_features={{"action": PolicyFeature(FeatureType.ACTION, (4,))}})
p = O2OTD3Policy(cfg); opt = torch.optim.Adam(p.get_optim_params(), 3e-4)
b = dict(obs=torch.randn(256, 16), action=torch.rand(256, 4) * 2 - 1, reward=-torch.ones(256),
         next_obs=torch.randn(256, 16), terminal=torch.zeros(256))
for i in range({updates} + 10):
    if i == 10: t = time.perf_counter()
    loss, _ = p.td3_loss(Batch(**b), 1); opt.zero_grad(); loss.backward(); opt.step(); p.update()
print((time.perf_counter() - t) / {updates} * 1000)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    return float(out.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=50)
    args = parser.parse_args()
    rows = []
    for busy in (False, True):
        burner = mp.Process(target=_burn, daemon=True) if busy else None
        if burner:
            burner.start()
        try:
            for threads in (1, 2):
                rows.append((busy, threads, ms_per_update(threads, args.updates)))
        finally:
            if burner:
                burner.terminate()
    print("| other CPU-bound process | torch threads | ms per update |\n|---|---|---|")
    for busy, threads, ms in rows:
        print(f"| {'yes' if busy else 'no'} | {threads} | {ms:.1f} |")


if __name__ == "__main__":
    main()
