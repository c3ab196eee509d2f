"""The bundled example problems: TOML problem files shipped as package data.

Every ``*.toml`` file in this package is an example, named by its file stem
(``"benchmark_ex2"`` is ``benchmark_ex2.toml``). They are installed with the
package, so they are at hand without a checkout of the repository:
:func:`names` lists them, :func:`load` reads one as a :class:`qftopt.Problem`,
:func:`path` gives its file (to pass to ``qftopt design`` or to copy and edit)
and :func:`describe` its one-line description (the ``[design] description`` of
the file). The command line accepts a bundled example's name wherever it takes
a problem file that does not exist (``qftopt design benchmark_ex2``).

Examples
--------
>>> import qftopt as qft
>>> "benchmark_ex2" in qft.examples.names()
True
>>> qft.examples.load("benchmark_ex2").name
'QFT Toolbox Example 2'
"""

from __future__ import annotations

import atexit
import contextlib
import tomllib
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import TYPE_CHECKING

from ..exceptions import InputError

if TYPE_CHECKING:  # pragma: no cover
    from ..io import Problem

__all__ = ["names", "path", "load", "describe", "resolve_problem_argument"]

_SUFFIX = ".toml"
# Holds the temporary copies of examples installed in a zip archive (as_file); closed at exit.
_EXTRACTED = contextlib.ExitStack()
atexit.register(_EXTRACTED.close)


def _package_files() -> Traversable:
    return resources.files(__name__)


def names() -> list[str]:
    """The names of the bundled example problems, sorted.

    Returns
    -------
    list of str
        File stems of the ``*.toml`` files of :mod:`qftopt.examples`.

    Examples
    --------
    >>> from qftopt import examples
    >>> examples.names()[:2]
    ['benchmark_ex2', 'heat_exchanger']
    """
    return sorted(entry.name[:-len(_SUFFIX)] for entry in _package_files().iterdir()
                  if entry.is_file() and entry.name.endswith(_SUFFIX))


def _resource(name: str) -> Traversable:
    """The resource of example ``name`` (with or without ``.toml``); InputError naming the valid ones."""
    if not isinstance(name, str):
        raise InputError(f"an example name must be a string, got {type(name).__name__} {name!r}")
    stem = name[:-len(_SUFFIX)] if name.endswith(_SUFFIX) else name
    valid = names()
    if stem not in valid:
        raise InputError(f"unknown example {name!r}; the bundled examples are: {', '.join(valid)}")
    return _package_files() / f"{stem}{_SUFFIX}"


def path(name: str) -> Path:
    """The problem file of a bundled example.

    Parameters
    ----------
    name : str
        One of :func:`names` (a trailing ``.toml`` is accepted).

    Returns
    -------
    pathlib.Path
        The installed file (a temporary copy, kept until the interpreter exits,
        when the package is imported from a zip archive).

    Raises
    ------
    InputError
        If ``name`` is not a bundled example; the message lists the valid names.

    Examples
    --------
    >>> from qftopt import examples
    >>> examples.path("benchmark_ex2").name
    'benchmark_ex2.toml'
    >>> examples.path("benchmark_ex2").is_file()
    True
    """
    res = _resource(name)
    if isinstance(res, Path):
        return res
    return _EXTRACTED.enter_context(resources.as_file(res))  # pragma: no cover (zip installs)


def load(name: str) -> Problem:
    """Read a bundled example problem.

    Parameters
    ----------
    name : str
        One of :func:`names` (a trailing ``.toml`` is accepted).

    Returns
    -------
    qftopt.Problem
        As :func:`qftopt.load_problem` reads it, with ``source`` the file of :func:`path`.

    Raises
    ------
    InputError
        If ``name`` is not a bundled example; the message lists the valid names.

    Examples
    --------
    >>> from qftopt import examples
    >>> pr = examples.load("benchmark_ex2")
    >>> pr.omega.tolist()
    [0.1, 0.5, 1.0, 15.0, 100.0]
    >>> examples.load("ex2")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    qftopt.exceptions.InputError: unknown example 'ex2'; the bundled examples are: benchmark_ex2, ...
    """
    from ..io import load_problem

    return load_problem(path(name))


def describe(name: str) -> str:
    """The one-line description of a bundled example (its file's ``[design] description``).

    Parameters
    ----------
    name : str
        One of :func:`names` (a trailing ``.toml`` is accepted).

    Returns
    -------
    str
        The description; the ``[design] name``, or ``name`` itself, if the file has none.

    Raises
    ------
    InputError
        If ``name`` is not a bundled example; the message lists the valid names.

    Examples
    --------
    >>> from qftopt import examples
    >>> examples.describe("benchmark_ex2").startswith("QFT Toolbox Example 2")
    True
    """
    design = tomllib.loads(_resource(name).read_text(encoding="utf-8")).get("design", {})
    return str(design.get("description") or design.get("name") or name)


def resolve_problem_argument(argument: str) -> str:
    """A command line's problem-file argument, with a bundled example's name taken as its file.

    An existing file always wins; otherwise a bundled example's name (with or
    without ``.toml``) becomes the path of that example. Anything else is
    returned unchanged, so that reading it reports the missing file.

    Parameters
    ----------
    argument : str
        What the user typed where a problem file is expected.

    Returns
    -------
    str
        The path to read.

    Examples
    --------
    >>> from qftopt.examples import resolve_problem_argument
    >>> resolve_problem_argument("benchmark_ex2").endswith("benchmark_ex2.toml")
    True
    >>> resolve_problem_argument("no/such/file.toml")
    'no/such/file.toml'
    """
    if Path(argument).exists():
        return argument
    stem = argument[:-len(_SUFFIX)] if argument.endswith(_SUFFIX) else argument
    if stem in names():
        return str(path(stem))
    return argument
