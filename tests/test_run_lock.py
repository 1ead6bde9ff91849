"""One writer per run directory (``utils/run_lock.py``): a second writer is refused in one line that names
the first, before it writes anything; a killed writer's lock is free again."""

from pathlib import Path

import pytest
from run_lock_helpers import held_by_another_process

import lerobot_policy_o2o  # noqa: F401  (registers the LeRobot configs)
from lerobot_o2o.scripts import train as train_cli
from lerobot_o2o.utils.run_lock import RunLockedError, lock_path, run_lock

ROOT = Path(__file__).resolve().parents[1]
RECIPE = ROOT / "configs" / "recipes" / "reach_state.json"


def test_a_second_writer_is_refused_with_the_holder_named(tmp_path):
    run = tmp_path / "run"
    with held_by_another_process(run) as holder:
        with pytest.raises(RunLockedError) as error, run_lock(run):
            pass
        message = str(error.value)
        assert f"{run} is being written by another process (pid {holder.pid} on " in message
        assert "run_lock" in message or "-c" in message  # its command line
        assert "\n" not in message
        assert lock_path(run).exists()  # the holder's lock is left alone
    with run_lock(run):  # the holder is gone (killed): the directory is free again
        assert lock_path(run).is_file()
    assert not lock_path(run).exists()  # released
    assert not run.exists()  # the lock never makes the directory


def test_a_lock_is_reentrant_within_a_process_and_left_by_a_kill_as_a_free_file(tmp_path):
    run = tmp_path / "run"
    with held_by_another_process(run):
        pass  # killed while holding it: its file stays, nobody holds it
    assert lock_path(run).is_file()
    with run_lock(run):
        with run_lock(run):  # run_cell holds its cell's lock, the trainer it calls takes it again
            pass
        assert lock_path(run).is_file()  # the outer hold goes on
    assert not lock_path(run).exists()


@pytest.mark.slow
def test_a_second_train_on_a_running_directory_is_refused_in_one_line(tmp_path, capsys):
    out = tmp_path / "run"
    with held_by_another_process(out) as holder:
        for extra in ([], ["--resume=true"]):
            with pytest.raises(SystemExit) as exit_info:
                train_cli.main([f"--config_path={RECIPE}", f"--output_dir={out}", *extra])
            assert exit_info.value.code == 2
            err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
            assert len(err) == 1 and f"being written by another process (pid {holder.pid} " in err[0], err
            assert not out.exists()  # nothing written
