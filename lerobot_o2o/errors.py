"""The error type for bad input: a setting, a file or a dataset that cannot work.

Every message names the problem and the fix. The console scripts print such an error as one line (exit
status 2); any other exception is a bug and keeps its traceback. The subclasses are also the built-in
error a caller would expect (``ConfigError`` is a ``ValueError``, ...), so ``except ValueError`` still works.
"""


class O2OError(Exception):
    """Bad input to lerobot-o2o (see the module docstring)."""


class ConfigError(O2OError, ValueError):
    """A setting, or a dataset or policy that does not fit the config."""


class InputNotFoundError(O2OError, FileNotFoundError):
    """A dataset, encoder, checkpoint or Hub repo that is not there."""


class OutputExistsError(O2OError, FileExistsError):
    """An output folder that would be replaced without being asked to."""
