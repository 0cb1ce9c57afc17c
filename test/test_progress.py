"""Progress lines of the long commands (tools/progress.py): shown on a
terminal, redrawn in place and cleared; nothing on a pipe or when disabled."""
from __future__ import annotations

import io

from unicycle_control.tools.progress import each


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_each_says_where_it_is_on_a_terminal_and_clears_its_line():
    out = Terminal()
    seen = []
    for bag in each(["bags/a", "bags/long_name"], "reading bag", prog="unicycle-identify", stream=out):
        seen.append((bag, out.getvalue().rsplit("\r", 1)[-1].rstrip()))
    assert seen == [("bags/a", "unicycle-identify: reading bag 1/2: bags/a"),
                    ("bags/long_name", "unicycle-identify: reading bag 2/2: bags/long_name")]
    assert out.getvalue().endswith("\r" + " " * len(seen[1][1]) + "\r"), "the line is cleared at the end"


def test_each_is_quiet_on_a_pipe_and_when_disabled():
    pipe, term = io.StringIO(), Terminal()
    assert list(each([1, 2, 3], "item", prog="p", stream=pipe)) == [1, 2, 3]
    assert list(each([1, 2, 3], "item", prog="p", stream=term, enabled=False)) == [1, 2, 3]
    assert pipe.getvalue() == term.getvalue() == ""
