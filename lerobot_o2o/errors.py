"""The error type for bad input: a setting, a file or a dataset that cannot work.

Every message names the problem and the fix. The console scripts print such an error as one line (exit
status 2); any other exception is a bug and keeps its traceback. The subclasses are also the built-in
error a caller would expect (``ConfigError`` is a ``ValueError``, ...), so ``except ValueError`` still works.
"""


class O2OError(Exception):
    """Bad input to lerobot-o2o (see the module docstring)."""


class ConfigError(O2OError, ValueError):
    """A setting, or a dataset or policy that does not fit the config."""


class WeightsMismatchError(ConfigError):
    """A policy folder whose weights do not fit the policy its config.json (or the run) describes."""


class InputNotFoundError(O2OError, FileNotFoundError):
    """A dataset, encoder, checkpoint or Hub repo that is not there."""


class OutputExistsError(O2OError, FileExistsError):
    """An output folder that would be replaced without being asked to."""


def install_one_line_errors() -> None:
    """Print a bad-input error that ends a program as one line (``<program>: error: ...``, exit status 1)
    instead of a traceback, as this package's own console scripts do. Installed when LeRobot's CLIs load
    the plugin (``lerobot_policy_o2o``), so ``lerobot-eval`` on a damaged policy folder says what is wrong in
    one line. Every other exception keeps the hook it had (a bug keeps its traceback)."""
    import sys
    from pathlib import Path

    previous = sys.excepthook
    if getattr(previous, "o2o_one_line", False):
        return

    def hook(kind, error, traceback):
        if issubclass(kind, O2OError):
            print(f"{Path(sys.argv[0]).name}: error: {error}", file=sys.stderr)
        else:
            previous(kind, error, traceback)

    hook.o2o_one_line = True
    sys.excepthook = hook
