"""How runs report: through :mod:`logging` only.

Every module logs under the ``refine`` logger and prints nothing. A run directory gets its
``refinement.log`` (:func:`run_log`, every record with its time, DEBUG included); the CLI adds a
:class:`ConsoleHandler` (INFO, one line per record) unless ``--quiet``. A library user sees what
they configure ``logging`` to show.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

LOG = logging.getLogger("refine")


class ConsoleHandler(logging.Handler):
    """One line per record on ``stream``. While progress bars are drawn (``bars``), lines go
    through ``tqdm.write`` so that the bars stay below them; a closed pipe
    (``autospec run ... | head``) silences the handler instead of raising in the run."""

    def __init__(self, stream: IO[str], bars: bool = False, level: int = logging.INFO) -> None:
        super().__init__(level)
        self.stream = stream
        self.bars = bars
        self.closed = False
        self.setFormatter(logging.Formatter("%(message)s"))

    def emit(self, record: logging.LogRecord) -> None:
        if self.closed:
            return
        try:
            msg = self.format(record)
            if self.bars:
                from tqdm import tqdm

                tqdm.write(msg, file=self.stream)
            else:
                self.stream.write(msg + "\n")
            self.stream.flush()
        except BrokenPipeError:
            self.closed = True
        except Exception:
            self.handleError(record)


@contextlib.contextmanager
def attached(handler: logging.Handler, logger: logging.Logger = LOG) -> Iterator[None]:
    """``handler`` on ``logger`` for the block, the logger passing everything down to DEBUG."""
    old = logger.level
    logger.addHandler(handler)
    if old == logging.NOTSET or old > logging.DEBUG:
        logger.setLevel(logging.DEBUG)
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.setLevel(old)
        handler.close()


def run_log(path: Path) -> contextlib.AbstractContextManager[Any]:
    """Append every record (with its time) to the run's log file for the block."""
    handler = logging.FileHandler(path, mode="a", encoding="utf-8")
    handler.setLevel(logging.DEBUG)
    handler.setFormatter(logging.Formatter("%(asctime)s %(message)s", "%Y-%m-%d %H:%M:%S"))
    return attached(handler)
