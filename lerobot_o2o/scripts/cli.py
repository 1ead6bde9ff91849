"""What every lerobot-o2o console script shares: draccus parsing and one-line errors for bad input."""

from __future__ import annotations

import logging
import re
import sys
from collections.abc import Callable, Sequence

from draccus.argparsing import ArgumentParser
from draccus.help_formatter import SimpleHelpFormatter
from draccus.utils import ParsingError

from lerobot_o2o.errors import O2OError
from lerobot_o2o.utils import field_help

# Errors that mean "bad input": shown as one line naming the problem and the fix, exit status 2. Any other
# exception is a bug and keeps its traceback.
USER_ERRORS = (O2OError,)


def run_cli[T](
    prog: str, config_class: type[T], run: Callable[[T], object], args: Sequence[str] | None = None
):
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("httpx").setLevel(logging.WARNING)  # else one INFO line per Hub HTTP request
    field_help.install()
    try:
        cfg = ArgumentParser(config_class, formatter_class=_HelpFormatter, prog=prog).parse_args(args)
        return run(cfg)
    except ParsingError as e:
        # draccus wraps errors raised in a config's __post_init__: show the validation message itself.
        cause = e.__cause__ or e
        while isinstance(cause, ParsingError) and cause.__cause__ is not None:
            cause = cause.__cause__
        _fail(prog, cause)
    except USER_ERRORS as e:
        _fail(prog, e)


def _fail(prog: str, error: BaseException) -> None:
    print(f"{prog}: error: {error}", file=sys.stderr)
    sys.exit(2)


class _HelpFormatter(SimpleHelpFormatter):
    """draccus' help formatter, with a literal % in a config field's comment ("90% success") kept as text:
    argparse %-formats every help string, and a bare % broke ``--help``."""

    def _get_help_string(self, action):
        return re.sub(r"%(?!\(default\))", "%%", super()._get_help_string(action) or "")
