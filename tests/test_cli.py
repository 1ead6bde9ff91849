"""The console scripts a user types first: ``--help`` works for every one, and bad input stops early."""

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENTRY_POINTS = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
SCRIPTS = sorted(ENTRY_POINTS)


@pytest.mark.parametrize("script", SCRIPTS)
def test_help_of_every_console_script(script, capsys):
    # the installed command exists; its entry point, called as the command calls it, prints the help
    import importlib

    assert (Path(sys.executable).parent / script).is_file()
    module, function = ENTRY_POINTS[script].split(":")
    with pytest.raises(SystemExit) as exit_info:
        getattr(importlib.import_module(module), function)(["--help"])
    out = capsys.readouterr().out
    assert exit_info.value.code == 0 and out.startswith("usage:") and "--" in out


@pytest.mark.slow
def test_a_console_script_runs_as_installed_without_import_notices():
    # one command in a process of its own (the others' entry points are called in this one, above): it
    # imports the envs, whose gymnasium-robotics import notice is silenced
    proc = subprocess.run(
        [str(Path(sys.executable).parent / "lerobot-o2o-record"), "--help"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.startswith("usage:") and "--" in proc.stdout
    assert "Adroit" not in proc.stderr


def test_quickstart_never_replaces_an_existing_output_dir_without_overwrite(tmp_path, capsys):
    from lerobot_o2o.scripts import quickstart

    kept = tmp_path / "out" / "mine.txt"
    kept.parent.mkdir()
    kept.write_text("a user's file")
    with pytest.raises(SystemExit) as exit_info:
        quickstart.main([f"--output_dir={kept.parent}"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "already exists: pass --overwrite=true" in err[0]
    assert kept.read_text() == "a user's file"


def test_progress_in_a_log_file_is_a_few_plain_lines_and_live_on_a_terminal():
    import io

    from lerobot_o2o.utils.progress import progress

    log = io.StringIO()
    for _ in progress(range(5000), desc="online", file=log):
        pass
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue() and 1 <= len(lines) <= 3, lines  # (one line per 30 s, and the end)
    assert lines[-1].startswith("online: 100%") and "5000/5000" in lines[-1]

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    live = Terminal()
    for _ in progress(range(3), desc="online", file=live, mininterval=0):
        pass
    assert live.getvalue().count("\r") >= 3  # redrawn in place


@pytest.mark.slow
def test_the_indexed_field_help_equals_draccus_own_for_every_field_a_parse_looks_up(monkeypatch):
    # every (class, field) that parsing lerobot-o2o-train's config and lerobot-eval's asks draccus for:
    # this package's configs, LeRobot's policies and envs, and their bases
    import draccus
    from draccus.wrappers import docstring
    from lerobot.configs.eval import EvalPipelineConfig

    import lerobot_policy_o2o  # noqa: F401  (registers the configs; installs the indexed lookup)
    from lerobot_o2o.rl.config import TrainConfig
    from lerobot_o2o.utils import field_help

    asked = []

    def recording(cls, name):
        asked.append((cls, name))
        return field_help.DRACCUS_LOOKUP(cls, name)

    monkeypatch.setattr(docstring, "get_attribute_docstring", recording)
    draccus.parse(TrainConfig, args=[])
    draccus.parse(EvalPipelineConfig, args=["--env.type=o2o_fetch", "--policy.type=o2o_td3"])
    assert len({cls for cls, _ in asked}) > 20 and len(asked) > 500  # LeRobot's policies among them
    for cls, name in set(asked):
        assert field_help.get_attribute_docstring(cls, name) == field_help.DRACCUS_LOOKUP(cls, name), (
            cls,
            name,
        )


def test_quickstarts_background_part_logs_its_output_and_reports_a_crash_with_its_traceback(tmp_path, capsys):
    # the main job's state part runs in a spawned process beside the pixel part; its output (Python's and
    # the C level's) goes to a log; a crash there stops the job naming that log, the traceback inside
    import operator

    from lerobot_o2o.scripts.quickstart import Background, BackgroundFailed

    log = tmp_path / "ok.log"
    with Background(print, ("the state part's line",), log) as part:
        part.wait()
    assert log.read_text() == "the state part's line\n"

    log = tmp_path / "crash.log"
    with Background(operator.truediv, (1, 0), log) as part, pytest.raises(BackgroundFailed) as failed:
        part.wait()
    assert str(log) in str(failed.value) and "exit code 1" in str(failed.value)
    assert "Traceback" in log.read_text() and "ZeroDivisionError" in log.read_text()
    assert "ZeroDivisionError" in capsys.readouterr().err  # the log's last lines, shown with the error


def test_quickstarts_background_part_stops_when_the_main_part_fails(tmp_path):
    import time

    from lerobot_o2o.scripts.quickstart import Background

    start = time.perf_counter()
    with pytest.raises(KeyboardInterrupt), Background(time.sleep, (120,), tmp_path / "sleep.log") as part:
        assert part.running()
        raise KeyboardInterrupt  # as Ctrl-C or an error in the pixel part would
    assert not part.running() and time.perf_counter() - start < 60


def test_quickstarts_background_part_gives_bad_input_as_its_one_line(tmp_path):
    # an O2OError in the background part (bad input, not a bug) comes back as that one line
    from lerobot_o2o.errors import InputNotFoundError, O2OError
    from lerobot_o2o.scripts.quickstart import Background

    refuse = InputNotFoundError("dataset folder 'x' does not exist: pass --dataset.root")
    with Background(_raise, (refuse,), tmp_path / "bad.log") as part, pytest.raises(O2OError) as refused:
        part.wait()
    assert str(refused.value) == "dataset folder 'x' does not exist: pass --dataset.root"
    assert "Traceback" not in (tmp_path / "bad.log").read_text()


def _raise(error: BaseException) -> None:
    raise error
