"""The CLI turns the library's progress callbacks into a status bar on a terminal and plain lines otherwise."""
from __future__ import annotations

import io
import sys

from qftopt import cli


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_plain_lines_when_not_a_terminal(capsys):
    cb, close = cli._message_progress(keep=False)
    cb("step one")
    cb("step two")
    close()
    assert capsys.readouterr().out.splitlines() == ["step one", "step two"]


def test_status_bar_on_a_terminal(monkeypatch):
    out, err = _Tty(), io.StringIO()
    monkeypatch.setattr(sys, "stdout", out)
    monkeypatch.setattr(sys, "stderr", err)
    cb, close = cli._message_progress(keep=False)
    cb("iteration 1 of the multistart")
    cb("verified: k_hf = 3")
    close()
    assert out.getvalue() == ""                          # transient: nothing left on stdout
    assert "verified: k_hf = 3" in err.getvalue()        # the bar showed the latest message
    out2, err2 = _Tty(), io.StringIO()
    monkeypatch.setattr(sys, "stdout", out2)
    monkeypatch.setattr(sys, "stderr", err2)
    cb, close = cli._message_progress(keep=True)         # the case study: the messages stay, as a log
    cb("[  1.0 s] LTIE templates")
    cb("[  2.0 s] QFT bounds")
    close()
    assert out2.getvalue().splitlines() == ["[  1.0 s] LTIE templates", "[  2.0 s] QFT bounds"]
    assert "QFT bounds" in err2.getvalue()
