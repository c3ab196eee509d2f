"""Exception hierarchy of qftopt.

Every error that qftopt raises on purpose derives from :class:`QFTError`, and
also from the matching built-in (``ValueError`` for bad input,
``RuntimeError`` for failed computations), so that ``except ValueError`` keeps
working in user code.
"""

from __future__ import annotations

__all__ = [
    "QFTError",
    "InputError",
    "ExpressionError",
    "SpecError",
    "ProblemFileError",
    "InfeasibleSpecError",
    "SynthesisError",
    "SimulationError",
]


class QFTError(Exception):
    """Base class of every error raised by qftopt."""


class InputError(QFTError, ValueError):
    """Invalid user input (a parameter, an array shape, a frequency...)."""


class ExpressionError(InputError):
    """A plant expression string is malformed or uses a forbidden construct.

    Attributes
    ----------
    token : str or None
        The offending token or construct, when one can be named.
    """

    def __init__(self, message: str, token: str | None = None):
        super().__init__(message)
        self.token = token


class SpecError(InputError):
    """A specification is malformed (bad bound, band, weight...)."""


class ProblemFileError(InputError):
    """A TOML problem file has a wrong key or value.

    Attributes
    ----------
    key : str or None
        The offending key (dotted path within the file).
    table : str or None
        The table the key sits in.
    """

    def __init__(self, message: str, key: str | None = None, table: str | None = None):
        super().__init__(message)
        self.key = key
        self.table = table


class InfeasibleSpecError(QFTError, RuntimeError):
    """The specifications cannot be met at some design frequency.

    Attributes
    ----------
    omega : float or None
        The (first) frequency in rad/s where no nominal loop value is allowed.
    specs : tuple of str
        The specs that bind there.
    result : object
        The partial result (for example the :class:`~qftopt.bounds.BoundSet`).
    """

    def __init__(self, message: str, omega: float | None = None,
                 specs: tuple[str, ...] = (), result: object = None):
        super().__init__(message)
        self.omega = omega
        self.specs = tuple(specs)
        self.result = result


class SynthesisError(QFTError, RuntimeError):
    """Controller synthesis failed; ``.result`` carries the (unsuccessful) result."""

    def __init__(self, message: str, result: object = None):
        super().__init__(message)
        self.result = result


class SimulationError(QFTError, RuntimeError):
    """A time-domain simulation failed (integrator error, blow-up...)."""
