"""Progress of the commands' long work on stderr: a line redrawn in place
on a terminal, a line every tenth of the work otherwise, nothing when
disabled (``--json``, or the caller's choice).

:class:`Progress` counts the batches and runs of a sweep on the cluster;
:func:`each` goes through items one at a time (the bags a command reads),
saying on a terminal which it is at.
"""
from __future__ import annotations

import sys
import time
from typing import Iterable, Iterator, Sequence, TypeVar

T = TypeVar("T")


def is_terminal(stream) -> bool:
    """Whether ``stream`` is a terminal (a line can be redrawn in place)."""
    return hasattr(stream, "isatty") and stream.isatty()


class Progress:
    """``[#####     ] 12/40 batches  6000/20000 runs  3.1 s`` on stderr:
    redrawn in place on a terminal, every 10 % otherwise, silent if disabled."""

    def __init__(self, tasks: int, runs: int, *, enabled: bool = True, stream=None) -> None:
        self.tasks, self.runs, self.enabled = tasks, runs, enabled
        self.stream = stream or sys.stderr
        self.tty = is_terminal(self.stream)
        self.start = time.perf_counter()
        self._tenth = -1

    def update(self, tasks_done: int, runs_done: int) -> None:
        if not self.enabled or self.tasks == 0:
            return
        tenth = (10 * tasks_done) // self.tasks
        if not self.tty and tenth == self._tenth and tasks_done != self.tasks:
            return
        self._tenth = tenth
        width = 30
        bar = "#" * (width * tasks_done // self.tasks)
        line = (f"[{bar:<{width}}] {tasks_done}/{self.tasks} batches  {runs_done}/{self.runs} runs  "
                f"{time.perf_counter() - self.start:.1f} s")
        end = "" if self.tty and tasks_done < self.tasks else "\n"
        print(("\r" if self.tty else "") + line, end=end, file=self.stream, flush=True)


def each(items: Sequence[T] | Iterable[T], what: str, *, prog: str, enabled: bool = True,
         stream=None) -> Iterator[T]:
    """The items, one at a time, with ``prog: what i/n: item`` before each
    on stderr when it is a terminal (redrawn in place, cleared at the end);
    nothing when disabled or when stderr is not a terminal (a log, a pipe)."""
    items = list(items)
    stream = stream or sys.stderr
    show = enabled and is_terminal(stream)
    width = 0
    for i, item in enumerate(items, start=1):
        if show:
            line = f"{prog}: {what} {i}/{len(items)}: {item}"
            print("\r" + line.ljust(width), end="", file=stream, flush=True)
            width = max(width, len(line))
        yield item
    if width:
        print("\r" + " " * width + "\r", end="", file=stream, flush=True)
