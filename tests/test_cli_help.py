"""Every command's --help shows an example command line that parses, and the exit codes."""
from __future__ import annotations

import shlex

import pytest

from qftopt.cli import _EXAMPLES, build_parser, main


@pytest.mark.parametrize("command", ["bounds", "design", "verify", "sweep", "fjr"])
def test_help_has_examples_that_parse(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert "example" in text and "exit codes: 0 success; 1" in text
    lines = [ln.strip() for ln in _EXAMPLES[command].splitlines() if ln.strip().startswith("qftopt ")]
    assert lines
    for ln in lines:
        args = build_parser().parse_args(shlex.split(ln)[1:])
        assert args.command == command
