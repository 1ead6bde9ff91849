"""Progress bars that stay readable in a log file.

On a terminal: tqdm's live bar. Written to a file or a pipe (a run started with ``> run.log 2>&1``, a
benchmark cell in the background), tqdm's redraws would be thousands of carriage-return updates on one
line; there the bar is a plain line every ``LOG_INTERVAL`` seconds instead (and when it ends).
"""

from __future__ import annotations

import sys

LOG_INTERVAL = 30.0  # seconds between progress lines in a log file


class _Lines:
    """A stream that writes each of tqdm's redraws as a line of its own."""

    def __init__(self, stream):
        self.stream = stream
        self.encoding = getattr(stream, "encoding", "utf-8")

    def write(self, text: str) -> None:
        for line in text.replace("\r", "\n").split("\n"):
            if line.strip():
                self.stream.write(line.strip() + "\n")

    def flush(self) -> None:
        self.stream.flush()


def progress(iterable=None, **kwargs):
    """``tqdm(iterable, **kwargs)``; on a stderr that is not a terminal, one plain ASCII line per
    ``LOG_INTERVAL`` seconds."""
    from tqdm import tqdm

    stream = kwargs.get("file") or sys.stderr
    if not (hasattr(stream, "isatty") and stream.isatty()):
        kwargs = {"mininterval": LOG_INTERVAL, "ascii": True, "ncols": 100, **kwargs, "file": _Lines(stream)}
    return tqdm(iterable, **kwargs)
