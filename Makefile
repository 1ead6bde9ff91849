# The project's commands. `make quickstart` on a fresh machine sets everything up and runs the main job.
PY := .venv/bin/python
export MUJOCO_GL ?= egl

.PHONY: setup quickstart test test-fast lint format benchmark table contact-sheets datasets

setup:  ## apt GL packages, .venv (Python 3.12), editable install with dev extras
	bash scripts/setup.sh

quickstart: setup  ## set up, then run the main job on the shipped default
	$(PY) -m lerobot_o2o.scripts.quickstart

# Two pytest workers (pytest-xdist): each test process is mostly one busy core; each worker has its own
# temporary Hub and caches (tests/conftest.py).
test:  ## the whole test suite (pytest exits non-zero when no test ran)
	$(PY) -m pytest -n 2 --durations=15

test-fast:  ## the inner loop: every test not marked slow, stopping at the first failure
	$(PY) -m pytest -n 2 -m "not slow" -x -q

lint:
	.venv/bin/ruff check . && .venv/bin/ruff format --check .

format:
	.venv/bin/ruff format . && .venv/bin/ruff check --fix .

datasets:  ## re-record the shipped datasets (10 episodes per task, expert and non-expert)
	for task in reach push pick_and_place; do for mode in expert non_expert; do \
	  $(PY) -m lerobot_o2o.scripts.record --config_path=configs/data/record/$${task}_$${mode}.json --overwrite=true || exit 1; \
	done; done

contact-sheets:  ## docs/cameras_<task>.png
	$(PY) benchmarks/contact_sheets.py

benchmark:  ## env throughput, render cost, expert success, recording time (minutes; not part of the tests)
	$(PY) benchmarks/env_throughput.py
	$(PY) benchmarks/expert_success.py
	$(PY) benchmarks/record_time.py
	$(PY) benchmarks/throughput.py

table:  ## aggregate every benchmark cell in benchmarks/results/ into table.md + figures, embedded in docs/benchmarks.md (cells: benchmarks/run_cell.py)
	$(PY) benchmarks/aggregate.py --page docs/benchmarks.md --readme README.md
