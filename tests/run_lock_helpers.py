"""A run directory's lock held by another process, for the tests of one writer per run."""

import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

HOLD = """
import sys, time
from lerobot_o2o.utils.run_lock import run_lock
with run_lock(sys.argv[1]):
    print("held", flush=True)
    time.sleep(120)
"""


@contextmanager
def held_by_another_process(directory: Path):
    """Yields the process holding ``directory``'s lock; kills it on exit."""
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(directory)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        yield holder
    finally:
        holder.kill()
        holder.wait()
